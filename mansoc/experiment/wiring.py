"""The society of one experiment: the blackboard, the agents and their serving tasks.

:func:`build_society` defines every blackboard key, writes the task, and makes the Conditioning
agent with its Object, Hand and Finger Prerogatives and — when the task asks for actuation — the
Actuation agent with its Equilibrium and Displacement Prerogatives, the envelope watch and the
regrasp agent, all under one :class:`~mansoc.society.agents.phases.PhaseAgent`.
:func:`condition` runs the Conditioning agent alone, with nothing recorded (scripts,
benchmarks); :func:`steady_heap` keeps the cyclic collector out of a run's way.
"""

from __future__ import annotations

import asyncio
import gc
from collections.abc import Awaitable, Callable, Coroutine, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mansoc.domain import kernels
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem
from mansoc.domain.partition import replaceable
from mansoc.experiment.loading import Experiment
from mansoc.io.execution import QueueHandPort
from mansoc.io.hardware import CommandQueue
from mansoc.society.agent import StatusSink
from mansoc.society.agents.actuation import (
    ActuationAgent,
    DisplacementPrerogative,
    EquilibriumPrerogative,
)
from mansoc.society.agents.conditioning import ConditioningAgent, ConditioningOutcome
from mansoc.society.agents.context import ConditioningMemo, ConditioningModels
from mansoc.society.agents.finger import FingerPrerogative
from mansoc.society.agents.hand import HandPrerogative
from mansoc.society.agents.object import ObjectPrerogative
from mansoc.society.agents.phases import Log, Motion, PhaseAgent
from mansoc.society.agents.regrasp import LiftTrial, RegraspAgent
from mansoc.society.agents.sensing import Sensing
from mansoc.society.agents.tracking import fingertip_goals
from mansoc.society.blackboard import Blackboard, Entry
from mansoc.society.clock import ControlClock
from mansoc.society.envelope import Envelope, EnvelopeWatch
from mansoc.society.scheduler import Scheduler, supervise
from mansoc.society.state import CONTACTS, EQUILIBRIUM, FINGERS, HAND_FRAME, KEYS, TASK, TaskState

__all__ = ["Society", "build_society", "condition", "steady_heap"]

Helpers = list[tuple[str, Coroutine[Any, Any, Any]]]


@dataclass
class Society:
    """One experiment's blackboard and agents, and the tasks that serve them."""

    board: Blackboard
    scheduler: Scheduler
    cond: ConditioningAgent
    phases: PhaseAgent
    memo: ConditioningMemo
    actuation: ActuationAgent | None = None
    regrasp: RegraspAgent | None = None
    helpers: Helpers = field(default_factory=list)

    def attach_hand(self, exp: Experiment, queue: CommandQueue) -> None:
        """Let Actuation and the regrasp agent command the hand through ``queue``."""
        if self.actuation is None or self.regrasp is None:
            return
        port = QueueHandPort(queue, exp.config.execution.stiffness, exp.config.execution.timeout_s)
        self.regrasp.port = port
        self.actuation.track = _tracker(exp, self.board, port)
        self.actuation.track_every = exp.config.execution.track_every
        sensing = Sensing(self.board, exp.models, self.memo)
        self.actuation.sensing = self.regrasp.sensing = sensing
        self.regrasp.whole_grips = self.actuation.equilibrium.grips
        self.actuation.displacement.nominal = sensing.nominal
        act = exp.config.actuation
        trial = None if act is None else act.lift_trial
        if trial is not None and trial.enabled:  # only where the hand senses the object
            self.regrasp.trial = LiftTrial(
                settle=trial.settle_ms / 1e3,
                hover=trial.hover_mm / 1e3,
                watch=trial.watch_ms / 1e3,
                max_slip=trial.max_slip_mm / 1e3,
            )


def build_society(
    exp: Experiment,
    scheduler: Scheduler,
    sink: StatusSink | None = None,
    board_sink: Callable[[Entry], None] | None = None,
    *,
    actuation: bool = True,
    log: Log | None = None,
    on_phase: Callable[[str], None] | None = None,
) -> Society:
    """The society of ``exp`` (see the module doc); ``board_sink`` sees every write, the first
    ones included; without ``actuation``, Conditioning alone."""
    models = exp.models
    board = Blackboard()
    for key, value_type in KEYS.items():
        board.define(key, value_type)
    if board_sink is not None:
        board.add_sink(board_sink)
    board.view("experiment", writes={"task"}).write(
        TASK,
        TaskState(
            robustness=[float(x) for x in exp.task.robustness],
            load=[float(x) for x in exp.task.load],
            labels=exp.task.requirement_labels(),
        ),
    )
    memo = ConditioningMemo()  # the run's: what its agents work out once and share
    obj = ObjectPrerogative(board, scheduler, models, memo, status_sink=sink)
    hand = HandPrerogative(board, scheduler, models, memo, status_sink=sink) if exp.hand else None
    finger = (
        FingerPrerogative(board, scheduler, models, memo, status_sink=sink) if exp.hand else None
    )
    cond = ConditioningAgent(board, scheduler, models, obj, hand, finger, status_sink=sink)
    helpers: Helpers = [("object", obj.serve())]
    if hand is not None and finger is not None:
        helpers += [("hand", hand.serve()), ("finger", finger.serve())]
    phases = PhaseAgent(board, scheduler, cond, log=log, on_phase=on_phase, status_sink=sink)
    society = Society(board, scheduler, cond, phases, memo, helpers=helpers)
    if actuation and exp.config.actuation is not None:
        _add_actuation(society, exp, sink, log)
    return society


def _add_actuation(
    society: Society, exp: Experiment, sink: StatusSink | None, log: Log | None = None
) -> None:
    """The Actuation agent, its prerogatives, the envelope watch and the regrasp agent."""
    cfg = exp.config.actuation
    assert cfg is not None
    board, scheduler, models = society.board, society.scheduler, exp.models
    env = cfg.envelope
    watch = EnvelopeWatch(
        Envelope(
            env.min_index,
            env.min_joint_weight,
            env.max_error,
            env.min_epsilon,
            max_slip=env.max_slip_mm / 1000.0,
            max_slip_speed=env.max_slip_speed_mm_s / 1000.0,
            max_cone_ratio=env.max_cone_ratio,
            max_contact_loss=env.max_contact_loss_ms / 1000.0,
            friction=float(models.obj.contact_model.friction),
        ),
        scheduler,
        log=None if log is None else (lambda text: log("warning", "envelope", text)),
    )
    gravity = np.array(cfg.gravity, dtype=float)
    memo = society.memo
    displacement = DisplacementPrerogative(board, scheduler, models, memo, status_sink=sink)
    watch.weights = displacement.weights
    if env.partitionable:
        watch.irreplaceable = _irreplaceable_check(
            board,
            models,
            memo,
            cfg.holding_grip,
            cfg.cone_margin,
            cfg.held_tilt_deg,
        )
    board.add_sink(watch)
    equilibrium = EquilibriumPrerogative(
        board,
        scheduler,
        models,
        cfg.mass,
        gravity,
        cfg.min_grip,
        memo,
        cone_margin=cfg.cone_margin,
        status_sink=sink,
    )
    society.actuation = ActuationAgent(
        board,
        scheduler,
        motion=cfg.motion,
        angle_deg=cfg.angle_deg,
        step_deg=cfg.step_deg,
        hold_steps=cfg.steps,
        displacement=displacement,
        equilibrium=equilibrium,
        status_sink=sink,
        hold_s=cfg.duration_s,
        clock=None
        if cfg.rate_hz is None
        else ControlClock(cfg.rate_hz, realtime_priority=cfg.realtime_priority),
    )
    society.regrasp = RegraspAgent(
        board,
        scheduler,
        models,
        watch,
        cfg.mass,
        gravity,
        cfg.min_grip,
        cfg.max_regrasps,
        status_sink=sink,
        memo=memo,
        cone_margin=cfg.cone_margin,
        held_grip=cfg.holding_grip,
        held_tilt_deg=cfg.held_tilt_deg,
    )
    if log is not None:
        society.regrasp.log = lambda text: log("warning", "regrasp", text)
        society.actuation.log = lambda text: log("warning", "actuation", text)
    society.helpers += [
        ("displacement", displacement.serve()),
        ("equilibrium", equilibrium.serve()),
        ("regrasp", society.regrasp.run()),
    ]
    phases = society.phases
    phases.actuation, phases.regrasp = society.actuation, society.regrasp
    phases.motion = Motion(cfg.motion, cfg.angle_deg)


def _tracker(
    exp: Experiment, board: Blackboard, port: QueueHandPort
) -> Callable[[bool], Awaitable[None]]:
    """Send the fingers' current sites (hand frame) to the hand, with the latest equilibrium's
    grips: the contacts being followed (``wait=False``: streamed)."""
    hand = exp.hand
    assert hand is not None
    view = board.view("tracking", reads={"fingers", "hand_frame", "equilibrium"})

    async def track(wait: bool = True) -> None:
        fingers, frame_entry = view.entry(FINGERS), view.entry(HAND_FRAME)
        if fingers is None or frame_entry is None:
            return
        frame = Transform.from_quaternion(
            frame_entry.value.quaternion_xyzw, frame_entry.value.position
        )
        eq = view.read(EQUILIBRIUM)
        grips = {} if eq is None or not eq.feasible else {c.name: c.force for c in eq.contacts}
        await port.track(fingertip_goals(hand.model, fingers.value, frame, grips), wait)

    return track


def _irreplaceable_check(
    board: Blackboard,
    models: ConditioningModels,
    memo: ConditioningMemo,
    min_grip: float,
    cone_margin: float = 0.0,
    tilt_deg: float = 0.0,
) -> Callable[[], list[str]]:
    """Contacts that no subset of the others could stand in for, at the latest equilibrium."""
    cache: dict[tuple[int, int], list[str]] = {}
    view = board.view("envelope", reads={"contacts", "equilibrium"})

    def check() -> list[str]:
        contacts, eq = view.entry(CONTACTS), view.entry(EQUILIBRIUM)
        if contacts is None or eq is None:
            return []
        key = (contacts.version, eq.version)
        if key not in cache:
            cs = memo.contacts_from(models, contacts.value)
            external = np.array(eq.value.external)
            cache.clear()
            named = contacts.value.contacts
            fingered = [j for j, c in enumerate(named) if c.finger is not None]
            ok = set(
                replaceable(
                    cs,
                    models.task,
                    external,
                    min_normal=min_grip,
                    tolerance=models.tolerance,
                    among=fingered,
                    cone_margin=cone_margin,
                    tilt_deg=tilt_deg,
                )
            )
            cache[key] = [named[j].name for j in fingered if j not in ok]
        return cache[key]

    return check


def condition(
    exp: Experiment, on_write: Callable[[Entry], None] | None = None
) -> tuple[ConditioningOutcome, ContactSystem]:
    """Run the Conditioning agent alone to its outcome, nothing recorded (no journal, no bus).

    For scripts and benchmarks (``on_write`` sees every blackboard write); ``run`` is the
    same society with its journal, hardware and actuation.
    """
    kernels.ready()
    scheduler = Scheduler()
    society = build_society(exp, scheduler, board_sink=on_write, actuation=False)
    cond = society.cond
    out: list[ConditioningOutcome] = []

    async def main() -> None:
        scheduler.grant("conditioning", "conditioning alone")
        out.append(await cond.run())

    with steady_heap():
        sup = asyncio.run(supervise(("conditioning", main()), society.helpers))
    if sup.exception is not None:
        raise sup.exception
    return out[0], cond.object.cs


_frozen = [0]


@contextmanager
def steady_heap() -> Iterator[None]:
    """Run a society with the objects alive before it out of the cyclic collector's way.

    Some 150 000 objects (modules — numba's and scipy's most — models, configs) exist before a
    run; a full collection over them cost ~10 ms and came mid-iteration, every few runs a
    100 ms stall. They are frozen (``gc.freeze``) for the run and unfrozen after it, so nothing
    the caller keeps stays exempt; what the run allocates is collected as usual.
    """
    if _frozen[0] == 0:
        gc.freeze()
    _frozen[0] += 1
    try:
        yield
    finally:
        _frozen[0] -= 1
        if _frozen[0] == 0:
            gc.unfreeze()
