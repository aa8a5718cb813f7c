"""The composition root: an experiment file becomes models, a society and its log.

``load`` validates the YAML, resolves the hand model, checks every contact's finger against it
and builds the domain models: the object with its contact model, the task, the starting contact
system, and the hand with a workspace model per finger (cached on disk). ``evaluate`` scores the
starting contact set without moving anything — the JSON of ``mansoc evaluate``. ``run`` builds
the blackboard, the agents and the scheduler, runs them under the supervisor with the MCAP
journal as the blackboard's sink, and writes ``run.mcap``, ``summary.json`` and ``figure.png``.
"""

from __future__ import annotations

import asyncio
import dataclasses
import gc
import json
import math
import subprocess
import time
from collections.abc import Callable, Coroutine, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from mansoc import __version__
from mansoc.config import (
    ExperimentConfig,
    hand_model_path,
    load_experiment,
    load_hand_model,
)
from mansoc.domain import kernels
from mansoc.domain.arm import ArmBound, Puma560
from mansoc.domain.conditioning import task_report
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem, GraspObject
from mansoc.domain.hand import FingerReach, Hand
from mansoc.domain.partition import holding_subsets
from mansoc.domain.task import Task
from mansoc.domain.workspace import WorkspaceModel
from mansoc.domain.workspace_cache import load_or_build
from mansoc.errors import ConfigError, MansocError
from mansoc.io.bridge import BusBridge
from mansoc.io.bus import AsyncBus, BusConfig, BusError, free_port
from mansoc.io.execution import Placement, QueueHandPort, execute_grasp, val_for_hand_frame
from mansoc.io.hardware import (
    CommandQueue,
    HardwareAborted,
    HardwareLink,
    spawn_proxies,
    stop_processes,
)
from mansoc.io.journal import BATCH, PLANNING_BATCH, Journal
from mansoc.io.recorder import Recorder
from mansoc.io.scene import SceneBuilder
from mansoc.society.agent import AgentStatus, StatusSink
from mansoc.society.agents.actuation import (
    ActuationAgent,
    ActuationOutcome,
    DisplacementPrerogative,
    EquilibriumPrerogative,
)
from mansoc.society.agents.conditioning import ConditioningAgent, ConditioningOutcome
from mansoc.society.agents.context import ConditioningModels, contacts_state, reach_all
from mansoc.society.agents.finger import FingerPrerogative
from mansoc.society.agents.hand import HandPrerogative
from mansoc.society.agents.object import ObjectPrerogative
from mansoc.society.agents.regrasp import RegraspAgent, RegraspImpossible, Replacement
from mansoc.society.blackboard import Blackboard, Entry
from mansoc.society.envelope import Envelope, EnvelopeWatch
from mansoc.society.scheduler import Scheduler, SupervisorResult, supervise
from mansoc.society.state import KEYS, SensedState, TaskState

__all__ = [
    "Experiment",
    "RunOptions",
    "RunResult",
    "condition",
    "evaluate",
    "load",
    "run",
]


@dataclass(frozen=True, eq=False)
class Experiment:
    """Everything an experiment file describes: the validated config and its domain models."""

    path: Path
    config: ExperimentConfig
    models: ConditioningModels

    # The models under the names the rest of the code reads them by.
    @property
    def obj(self) -> GraspObject:
        return self.models.obj

    @property
    def task(self) -> Task:
        return self.models.task

    @property
    def contacts(self) -> ContactSystem:
        """The starting contact system."""
        return self.models.start

    @property
    def contact_names(self) -> tuple[str, ...]:
        return self.models.names

    @property
    def contact_fingers(self) -> tuple[str | None, ...]:
        return self.models.fingers

    @property
    def hand(self) -> Hand | None:
        return self.models.hand

    @property
    def hand_frame(self) -> Transform | None:
        return self.models.hand_frame

    def finger_reaches(self, contacts: ContactSystem | None = None) -> list[FingerReach]:
        """The Finger Prerogative for every contact that has a finger, at the hand frame."""
        if self.hand_frame is None:
            return []
        reaches = reach_all(self.models, self.hand_frame, contacts or self.contacts)
        return [reaches[i] for i in sorted(reaches)]


def load(path: Path | str, *, progress: bool = True) -> Experiment:
    """Load an experiment file and build its models. ConfigError on any bad input."""
    p = Path(path)
    cfg = load_experiment(p)
    surface = cfg.object.surface()
    obj = GraspObject.with_friction(surface, cfg.object.friction, cfg.object.torque_scale)
    task = Task(np.array(cfg.task.robustness), np.array(cfg.task.load), cfg.task.error)
    u, v = zip(*(c.start.uv for c in cfg.contacts), strict=True)
    contacts = obj.contacts(np.array(u), np.array(v))

    hand: Hand | None = None
    frame: Transform | None = None
    arm: ArmBound | None = None
    clearance = 0.0
    if cfg.hand is not None:
        model = load_hand_model(hand_model_path(cfg.hand.model, p))
        for i, c in enumerate(cfg.contacts):
            if c.finger is not None and c.finger not in model.finger_names:
                raise ConfigError(
                    f"hand {model.name!r} has no finger {c.finger!r}"
                    f" (it has {', '.join(model.finger_names)})",
                    path=str(p),
                    field=f"contacts[{i}].finger",
                )
        workspaces: dict[str, WorkspaceModel] = {}
        by_key: dict[str, WorkspaceModel] = {}
        for spec in model.fingers:
            ws, _ = load_or_build(
                spec.model, cfg.hand.workspace_bin, progress=progress, label=spec.name
            )
            workspaces[spec.name] = by_key.setdefault(ws.key, ws)
        clearance = cfg.hand.clearance
        hand = Hand(model, workspaces)
        frame = cfg.hand.frame.transform()
        arm = _arm_bound(cfg, frame)
        if arm is not None and not arm.reaches(frame):
            margin = arm.margin_of(frame)
            raise ConfigError(
                "the arm cannot reach the starting hand frame"
                + (
                    " at all"
                    if margin == -math.inf
                    else f" with a {cfg.world.joint_margin_deg:g}° joint margin"
                    f" (best {math.degrees(margin):.2f}°)"
                ),
                path=str(p),
                field="hand.frame",
            )

    cond = cfg.conditioning
    models = ConditioningModels(
        obj=obj,
        task=task,
        start=contacts,
        names=tuple(ct.name for ct in cfg.contacts),
        fingers=tuple(ct.finger for ct in cfg.contacts),
        fixed=tuple(ct.fixed for ct in cfg.contacts),
        hand=hand,
        hand_frame=frame,
        clearance=clearance,
        max_iterations=cond.max_iterations,
        tolerance=cond.tolerance,
        object_step=cond.object_step,
        hand_step=cond.hand_step,
        hand_rotation_step=math.radians(cond.hand_rotation_step_deg),
        min_hand_step=cond.min_hand_step,
        hand_pattern_moves=cond.hand_pattern_moves,
        arm=arm,
    )
    return Experiment(path=p, config=cfg, models=models)


def _arm_bound(cfg: ExperimentConfig, start: Transform) -> ArmBound | None:
    """The arm as it bounds the hand, from the experiment's ``world`` (None: no arm)."""
    world = cfg.world
    if world.arm == "none":
        return None
    tool = world.tool.transform()
    margin = math.radians(world.joint_margin_deg)
    if world.object is not None:
        return ArmBound(Puma560(), world.object.transform(), tool, margin)
    return ArmBound.at_ready(Puma560(), start, tool, margin)


def arm_report(models: ConditioningModels, frame: Transform | None) -> dict[str, Any] | None:
    """Whether the arm reaches ``frame`` with its joint margin, the largest margin it keeps
    there (degrees, null when out of reach) and that solution's joints (degrees); None without
    an arm or a hand."""
    arm = models.arm
    if arm is None or frame is None:
        return None
    margin = arm.margin_of(frame)
    joints = arm.joints(frame)
    return {
        "reaches": bool(margin >= arm.margin),  # what ArmBound.reaches decides
        "joint_margin_deg": math.degrees(margin) if math.isfinite(margin) else None,
        "required_margin_deg": math.degrees(arm.margin),
        "joints_deg": None if joints is None else [math.degrees(float(q)) for q in joints],
    }


def _finite_or_none(x: float) -> float | None:
    """JSON has no infinity: the task scale of a task without requirements is null."""
    return x if math.isfinite(x) else None


def _floats(a: Any) -> list[float]:
    return [float(x) for x in np.asarray(a, dtype=float).reshape(-1)]


def _contact_list(models: ConditioningModels, cs: ContactSystem) -> list[dict[str, Any]]:
    """The contacts as JSON: name, finger, fixed, u, v, position and normal (object frame)."""
    return [c.model_dump(mode="json") for c in contacts_state(models, cs, 0).contacts]


def evaluate(exp: Experiment) -> dict[str, Any]:
    """Evaluate the starting contact set: task error, rank, epsilon, residuals, finger reach."""
    ev = exp.contacts.evaluate(exp.task)
    labels = exp.task.requirement_labels()
    reaches = {r.finger: r for r in exp.finger_reaches()}
    fingers = []
    for name, finger in zip(exp.contact_names, exp.contact_fingers, strict=True):
        if finger is not None:
            fingers.append({**reaches[finger].to_json(), "contact": name})
    return {
        "name": exp.config.name,
        "task_error": exp.task.error,
        "error": ev.error,
        "rank": ev.rank,
        "epsilon": exp.contacts.epsilon,
        "task_scale": _finite_or_none(exp.contacts.task_scale(exp.task)),
        "requirements": [
            {
                "label": labels[i],
                "wrench": _floats(ev.requirements[i]),
                "residual": _floats(ev.residuals[i]),
                "error": float(ev.residual_norms2[i]),
                **({} if ev.closest is None else {"closest": _floats(ev.closest[i])}),
            }
            for i in range(ev.requirements.shape[0])
        ],
        "contacts": _contact_list(exp.models, exp.contacts),
        "fingers": fingers,
        "arm": arm_report(exp.models, exp.hand_frame),
    }


# -- running a conditioning experiment ------------------------------------------------------------


@dataclass
class RunResult:
    """What ``run`` produced: the summary and where the files are."""

    summary: dict[str, Any]
    out_dir: Path
    mcap: Path
    summary_path: Path
    figure: Path | None

    @property
    def exit_code(self) -> int:
        status = self.summary["status"]
        if status in ("satisfied", "converged", "iteration_limit", "completed"):
            return 0
        return 3 if status == "aborted" else 1


@dataclass
class RunOptions:
    """How to run: hardware mode, bus endpoints and prefix, run id, outputs."""

    hardware: str | None = None  # None: the config's choice
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    prefix: str = "mansoc"
    run_id: str | None = None
    figure: bool = True
    proxy_wait_s: float = 20.0
    on_event: Callable[[str, dict[str, Any]], None] | None = None


@dataclass
class _Outcome:
    cond: ConditioningAgent
    scheduler: Scheduler
    sup: SupervisorResult
    conditioning_s: float
    aborted: str | None = None
    finished: bool = False
    board: Blackboard | None = None
    actuation: ActuationOutcome | None = None
    replacements: list[Replacement] = field(default_factory=list)
    preemptions: int = 0
    execution: dict[str, Any] | None = None
    proxy_status: dict[str, dict[str, Any]] = field(default_factory=dict)
    hardware: dict[str, Any] | None = None


def _conditioning_society(
    exp: Experiment,
    scheduler: Scheduler,
    sink: StatusSink | None = None,
    board_sink: Callable[[Entry], None] | None = None,
) -> tuple[Blackboard, ConditioningAgent, list[tuple[str, Coroutine[Any, Any, Any]]]]:
    """The blackboard (with the task on it), the Conditioning agent and its prerogatives'
    serving tasks; ``board_sink`` sees every write, the first ones included."""
    models = exp.models
    board = Blackboard()
    for key, value_type in KEYS.items():
        board.define(key, value_type)
    if board_sink is not None:
        board.add_sink(board_sink)
    board.view("experiment", writes={"task"}).write(
        "task",
        TaskState(
            robustness=[float(x) for x in exp.task.robustness],
            load=[float(x) for x in exp.task.load],
            labels=exp.task.requirement_labels(),
        ),
    )
    obj = ObjectPrerogative(board, scheduler, models, status_sink=sink)
    hand = HandPrerogative(board, scheduler, models, status_sink=sink) if exp.hand else None
    finger = FingerPrerogative(board, scheduler, models, status_sink=sink) if exp.hand else None
    cond = ConditioningAgent(board, scheduler, models, obj, hand, finger, status_sink=sink)
    helpers: list[tuple[str, Coroutine[Any, Any, Any]]] = [("object", obj.serve())]
    if hand is not None and finger is not None:
        helpers += [("hand", hand.serve()), ("finger", finger.serve())]
    return board, cond, helpers


def condition(
    exp: Experiment, on_write: Callable[[Entry], None] | None = None
) -> tuple[ConditioningOutcome, ContactSystem]:
    """Run the Conditioning agent alone to its outcome, nothing recorded (no journal, no bus).

    For scripts and benchmarks (``on_write`` sees every blackboard write); :func:`run` is the
    same society with its journal, hardware and actuation.
    """
    kernels.ready()
    scheduler = Scheduler()
    exp = dataclasses.replace(exp, models=exp.models.fresh())  # every run starts cold
    _, cond, helpers = _conditioning_society(exp, scheduler, board_sink=on_write)
    out: list[ConditioningOutcome] = []

    async def main() -> None:
        scheduler.grant("conditioning", "conditioning alone")
        out.append(await cond.run())

    with steady_heap():
        sup = asyncio.run(supervise(("conditioning", main()), helpers))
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


class SafeHalt(MansocError):
    """The run was halted safely (a hardware fault): every agent stops, nothing more is sent."""


async def _society(
    exp: Experiment,
    journal: Journal,
    options: RunOptions,
    run_id: str,
    hardware: str,
    out: Path,
    finish: Callable[[_Outcome], None],
) -> _Outcome:
    scheduler = Scheduler(on_switch=journal.attention)
    sink = journal.agent
    board, cond, helpers = _conditioning_society(exp, scheduler, sink, journal.blackboard)
    models, hand = exp.models, cond.hand
    helpers.append(("recorder-flush", journal.recorder.flush_periodically()))
    actuation, regrasp = _actuation_agents(exp, board, scheduler, sink, helpers)

    state = _Outcome(cond, scheduler, SupervisorResult("ok"), 0.0, board=board)
    bus: AsyncBus | None = None
    procs: list[subprocess.Popen[bytes]] = []
    try:
        queue: CommandQueue | None = None
        if hardware != "none":
            bus, procs, link, queue = await _connect_hardware(
                exp, journal, board, scheduler, options, run_id, hardware, out, state
            )
            helpers.append(("watchdog", link.watchdog()))
            if actuation is not None and regrasp is not None:
                port = QueueHandPort(
                    queue, exp.config.execution.stiffness, exp.config.execution.timeout_s
                )
                regrasp.port = port
                actuation.track = _tracker(exp, board, port)
            if exp.config.execution.states == "intermediate" and hand is not None:
                helpers.append(("intermediate", _send_intermediate(exp, board, queue)))

        halted: list[bool] = []

        def log_halt() -> None:
            if not halted:
                halted.append(True)
                journal.log("warning", "halt", f"safe halt, no further commands: {state.aborted}")

        async def halt() -> None:
            await scheduler.attention("halt")
            log_halt()
            # Ends the society: an agent waiting for an attention it will never get again
            # (Actuation, preempted) would otherwise wait for ever.
            raise SafeHalt(state.aborted or "halted")

        helpers.append(("halt", halt()))

        async def main() -> None:
            journal.batch_size = PLANNING_BATCH
            outcome = await cond.run()
            journal.flush()  # its record complete: the journal's cost is part of its time
            journal.batch_size = BATCH  # what follows may be a control loop
            # The Conditioning agent alone, from taking the attention (as outcome.wall_s)
            state.conditioning_s = time.perf_counter() - (cond.started or t0)
            await execute(outcome)
            if actuation is not None and state.aborted is None:
                if outcome.status == "iteration_limit":
                    journal.log("warning", "actuation", "conditioning stopped at its limit")
                motion = exp.config.actuation
                assert motion is not None
                assert regrasp is not None
                regrasp.arm()
                scheduler.grant(
                    "actuation",
                    f"conditioned grasp ({outcome.status}): actuation, {motion.motion}"
                    + (f" {motion.angle_deg:g}°" if motion.motion == "rotate" else ""),
                )
                state.actuation = await actuation.run()

        async def execute(outcome: ConditioningOutcome) -> None:
            if queue is None or outcome.status not in ("satisfied", "converged", "iteration_limit"):
                return
            if hand is None:
                journal.log("info", "execution", "no hand: nothing to execute")
                return
            scheduler.grant("execution", f"conditioning {outcome.status}: executing the grasp")
            await scheduler.attention("execution")
            cfg = exp.config.execution
            state.execution = await execute_grasp(
                queue,
                models,
                cond.object.cs,
                hand.frame,
                _placement(exp),
                stiffness=cfg.stiffness,
                guarded=cfg.guarded,
                timeout_s=cfg.timeout_s,
            )
            for device in ("arm", "hand"):  # the proxies' own account, not a sampled state
                reply = await queue.submit(device, {"op": "status"}, timeout=5.0)
                if reply.get("ok"):
                    state.proxy_status[device] = reply["state"]
            scheduler.grant(None, "grasp executed" if state.execution["ok"] else "execution failed")

        if state.aborted is None:
            scheduler.grant("conditioning", "run started: conditioning the grasp")
            t0 = time.perf_counter()
            state.sup = await supervise(("conditioning", main()), helpers)
            if scheduler.holder == "halt":  # the society may end before the halt agent starts
                scheduler.settle()
                log_halt()
            if state.conditioning_s == 0.0:  # it never finished: the time until the run ended
                state.conditioning_s = time.perf_counter() - t0
            if regrasp is not None:
                state.replacements = list(regrasp.replacements)
            if actuation is not None:
                state.preemptions = actuation.preemptions
            if isinstance(state.sup.exception, RegraspImpossible) and state.aborted is None:
                state.aborted = f"regrasp impossible: {state.sup.exception}"
                journal.log("error", "regrasp", state.aborted)
        else:
            for _, coro in helpers:
                coro.close()
        finish(state)  # the summary goes out while the bus is still open
    finally:
        state.finished = True
        if state.hardware is not None:
            state.hardware["link"].closing()
        if procs:
            await asyncio.to_thread(stop_processes, procs)
        if bus is not None:
            bus.close()
    return state


def _actuation_agents(
    exp: Experiment,
    board: Blackboard,
    scheduler: Scheduler,
    sink: Callable[[AgentStatus], None],
    helpers: list[tuple[str, Coroutine[Any, Any, Any]]],
) -> tuple[ActuationAgent | None, RegraspAgent | None]:
    """The Actuation agent, its prerogatives and the regrasp agent, when the task asks for them."""
    cfg = exp.config.actuation
    if cfg is None:
        return None, None
    models = exp.models
    env = cfg.envelope
    watch = EnvelopeWatch(
        Envelope(env.min_index, env.min_joint_weight, env.max_error, env.min_epsilon), scheduler
    )
    gravity = np.array(cfg.gravity, dtype=float)
    displacement = DisplacementPrerogative(board, scheduler, models, status_sink=sink)
    watch.weights = displacement.weights
    if env.partitionable:
        watch.irreplaceable = _irreplaceable_check(board, models, cfg.min_grip)
    board.add_sink(watch)
    equilibrium = EquilibriumPrerogative(
        board, scheduler, models, cfg.mass, gravity, cfg.min_grip, status_sink=sink
    )
    actuation = ActuationAgent(
        board,
        scheduler,
        motion=cfg.motion,
        angle_deg=cfg.angle_deg,
        step_deg=cfg.step_deg,
        hold_steps=cfg.steps,
        displacement=displacement,
        equilibrium=equilibrium,
        status_sink=sink,
    )
    regrasp = RegraspAgent(
        board,
        scheduler,
        models,
        watch,
        cfg.mass,
        gravity,
        cfg.min_grip,
        cfg.max_regrasps,
        status_sink=sink,
    )
    helpers += [
        ("displacement", displacement.serve()),
        ("equilibrium", equilibrium.serve()),
        ("regrasp", regrasp.run()),
    ]
    return actuation, regrasp


def _tracker(exp: Experiment, board: Blackboard, port: QueueHandPort) -> Callable[[], Any]:
    """Send the fingers' current sites (hand frame) to the hand: the contacts being followed."""
    hand = exp.hand
    assert hand is not None

    async def track() -> None:
        fingers, frame_entry = board.entry("fingers"), board.entry("hand_frame")
        if fingers is None or frame_entry is None:
            return
        frame = Transform.from_quaternion(
            frame_entry.value.quaternion_xyzw, frame_entry.value.position
        )
        to_hand = frame.inverse()
        goals = []
        for f in fingers.value.fingers:
            if f.joints is None or f.tip is None:
                continue
            spec = hand.model.finger(f.name)
            distal = spec.mount.apply_vector(spec.model.distal_direction(np.array(f.joints)))
            goals.append((f.name, to_hand.apply(np.array(f.tip)), distal))
        await port.track(goals)

    return track


def _irreplaceable_check(
    board: Blackboard, models: ConditioningModels, min_grip: float
) -> Callable[[], list[str]]:
    """Contacts that no subset of the others could stand in for, at the latest equilibrium."""
    cache: dict[tuple[int, int], list[str]] = {}

    def check() -> list[str]:
        contacts, eq = board.entry("contacts"), board.entry("equilibrium")
        if contacts is None or eq is None:
            return []
        key = (contacts.version, eq.version)
        if key not in cache:
            cs = models.contacts_from(contacts.value)
            external = np.array(eq.value.external)
            cache.clear()
            cache[key] = [
                c.name
                for j, c in enumerate(contacts.value.contacts)
                if c.finger is not None
                and not holding_subsets(
                    cs,
                    models.task,
                    external,
                    min_normal=min_grip,
                    tolerance=models.tolerance,
                    without=[j],
                    sizes=(len(cs) - 1,),
                )
            ]
        return cache[key]

    return check


async def _connect_hardware(
    exp: Experiment,
    journal: Journal,
    board: Blackboard,
    scheduler: Scheduler,
    options: RunOptions,
    run_id: str,
    hardware: str,
    out: Path,
    state: _Outcome,
) -> tuple[AsyncBus, list[subprocess.Popen[bytes]], HardwareLink, CommandQueue]:
    listen = options.listen
    if not listen and (hardware == "embedded" or not options.connect):
        listen = (f"tcp/127.0.0.1:{free_port()}",)
    bus = AsyncBus.open(BusConfig(listen=listen, connect=options.connect, prefix=options.prefix))
    bus.token(bus.keys.run_alive(run_id))
    journal.subscribe(BusBridge(bus, run_id))
    queue = CommandQueue(bus, journal)
    hw_view = board.view("hardware", writes={"hw_arm", "hw_hand"})

    def on_state(device: str, payload: dict[str, Any]) -> None:
        core = ("device", "seq", "t", "busy", "rejected", "executed")
        hw_view.write(
            f"hw_{device}",
            SensedState(
                device=device,
                seq=int(payload.get("seq", 0)),
                t=float(payload.get("t", 0.0)),
                busy=bool(payload.get("busy")),
                rejected=int(payload.get("rejected", 0)),
                executed=int(payload.get("executed", 0)),
                data={k: v for k, v in payload.items() if k not in core},
            ),
        )

    def on_lost(device: str, cause: str) -> None:
        reason = f"{device} proxy lost ({cause})"
        if state.finished:
            return  # the run is over: proxies stopping now are not a fault
        if state.aborted is None:
            state.aborted = reason
            journal.log("error", f"hw/{device}", reason)
            queue.halt(reason)
            scheduler.interrupt(reason, to="halt")

    link = HardwareLink(bus, journal, on_lost=on_lost, on_state=on_state)
    link.start()
    procs = spawn_proxies(listen[0], options.prefix, out) if hardware == "embedded" else []
    try:
        await link.wait_alive(options.proxy_wait_s)
        journal.log("info", "hardware", f"proxies alive ({hardware}): {', '.join(link.devices)}")
    except BusError as exc:
        state.aborted = str(exc)
        journal.log("error", "hardware", str(exc))
    state.hardware = {"mode": hardware, "endpoints": list(listen or options.connect), "link": link}
    return bus, procs, link, queue


async def _send_intermediate(exp: Experiment, board: Blackboard, queue: CommandQueue) -> None:
    """Send each new hand frame to the arm as it is planned (latest first; planning never waits)."""
    view = board.view("intermediate", reads={"hand_frame"})
    placement = _placement(exp)
    while True:
        await view.changed(["hand_frame"])
        hf = view.read("hand_frame")
        frame = Transform.from_quaternion(hf.quaternion_xyzw, hf.position)
        try:
            await queue.submit("arm", {"op": "move", "val": val_for_hand_frame(placement, frame)})
        except HardwareAborted:
            return


def _placement(exp: Experiment) -> Placement:
    arm = exp.models.arm
    if arm is not None:
        return Placement(arm.object_in_world, arm.hand_on_flange)
    world = exp.config.world
    tool = world.tool.transform()
    if world.object is not None:
        return Placement(world.object.transform(), tool)
    assert exp.hand_frame is not None
    return Placement.default(exp.hand_frame, tool)


def default_out_dir(config_path: Path) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{config_path.stem}-{stamp}"


def run(
    exp: Experiment, out_dir: Path | None = None, options: RunOptions | None = None
) -> RunResult:
    """Condition the grasp of ``exp`` (and execute it on the proxies), writing run.mcap,
    summary.json and figure.png to ``out_dir``."""
    opts = options or RunOptions()
    exp = dataclasses.replace(exp, models=exp.models.fresh())  # nothing remembered from before
    hardware = opts.hardware or exp.config.hardware
    if exp.hand is None:
        hardware = "none"  # nothing for a hand or an arm to do
    out = out_dir or default_out_dir(exp.path)
    out.mkdir(parents=True, exist_ok=True)
    run_id = opts.run_id or f"{exp.config.name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    mcap_path = out / "run.mcap"
    metadata = {
        "experiment": {
            "name": exp.config.name,
            "path": str(exp.path),
            "yaml": exp.path.read_text(encoding="utf-8"),
        },
        "mansoc": {"version": __version__, "run_id": run_id, "hardware": hardware},
    }
    error_initial = exp.contacts.evaluate(exp.task).error
    kernels.ready()  # process set-up, not the run's time
    t_start = time.perf_counter()
    palm = None
    if exp.hand is not None:
        ps = exp.hand.model.palm_size
        palm = (float(ps[0]), float(ps[1]), float(ps[2]))
    scene = SceneBuilder(exp.obj.surface, exp.obj.contact_model.friction, palm)
    with Recorder(mcap_path, metadata=metadata) as recorder:
        journal = Journal(recorder, scene)
        if opts.on_event is not None:
            journal.subscribe(opts.on_event)
        journal.log("info", "experiment", f"run {run_id} of {exp.config.name} started")
        summary: dict[str, Any] = {}

        def finish(outcome: _Outcome) -> None:
            journal.flush()  # the final state drawn before the messages are counted
            sup = outcome.sup
            if sup.status == "failed" and outcome.aborted is None:
                journal.log("error", sup.agent or "?", sup.error or "failed", sup.traceback)
            summary.update(_summary(exp, outcome, error_initial, t_start))
            summary["run_id"] = run_id
            summary["messages_logged"] = recorder.messages + 1
            journal.summary(summary)

        with steady_heap():
            asyncio.run(_society(exp, journal, opts, run_id, hardware, out, finish))
    summary_path = out / "summary.json"
    summary_path.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    fig_path: Path | None = None
    if opts.figure:
        from mansoc.io.plots import plot_run

        fig_path = out / "figure.png"
        plot_run(mcap_path, fig_path)
    return RunResult(summary, out, mcap_path, summary_path, fig_path)


def _summary(
    exp: Experiment, run: _Outcome, error_initial: float, t_start: float
) -> dict[str, Any]:
    cond, scheduler, sup = run.cond, run.scheduler, run.sup
    conditioning_s = run.conditioning_s
    cs = cond.object.cs
    ev = task_report(cs, exp.task)  # as the last /bb/task_error has it
    outcome = cond.outcome
    if run.aborted is not None:
        status, reason = "aborted", run.aborted
    elif sup.status == "failed" or outcome is None:
        status, reason = "failed", f"agent {sup.agent} failed: {sup.error}"
    elif run.execution is not None and not run.execution["ok"]:
        status = "failed"
        reason = f"execution failed at {run.execution['failed_step']}: {run.execution['error']}"
    elif run.actuation is not None:
        status, reason = run.actuation.status, run.actuation.reason
    else:
        status, reason = outcome.status, outcome.reason
    frame = cond.hand.frame if cond.hand is not None else None
    reaches = reach_all(cond.models, frame, cs) if frame is not None else {}
    return {
        "name": exp.config.name,
        "config": str(exp.path),
        "status": status,
        "reason": reason,
        "iterations": cond.iterations,
        "object_converged_at": outcome.object_converged_at if outcome else None,
        "wall_s": time.perf_counter() - t_start,
        "conditioning_s": conditioning_s,
        "error_initial": error_initial,
        "error_final": ev.error,
        "epsilon_final": cs.epsilon,
        "task_scale_final": _finite_or_none(cs.task_scale(exp.task)),
        "task_error": exp.task.error,
        "rank_final": ev.rank,
        "contacts": _contact_list(exp.models, cs),
        "hand_frame": frame.to_json() if frame is not None else None,
        "arm": arm_report(cond.models, frame),
        "fingers": [
            {
                "name": r.finger,
                "contact": exp.contact_names[i],
                "reachable": r.reachable,
                "joints": _floats(r.joints) if r.reachable else None,
                "index": float(r.index),
            }
            for i, r in sorted(reaches.items())
        ],
        "attention_switches": [s.to_json() for s in scheduler.switches],
        "hardware": _hardware_summary(run),
        "actuation": _actuation_summary(exp, run),
        "messages_logged": 0,
        "kernels": kernels.backend(),
    }


def _actuation_summary(exp: Experiment, run: _Outcome) -> dict[str, Any] | None:
    cfg = exp.config.actuation
    if cfg is None:
        return None
    final: dict[str, Any] = {}
    if run.board is not None:
        for key in ("contacts", "fingers", "equilibrium"):
            e = run.board.entry(key)
            if e is not None:
                final[key] = e.value.model_dump(mode="json")
    return {
        "motion": cfg.motion,
        "target_deg": cfg.angle_deg if cfg.motion == "rotate" else 0.0,
        "angle_deg": run.actuation.angle_deg if run.actuation else None,
        "steps": run.actuation.steps if run.actuation else None,
        "preemptions": run.preemptions,
        "replacements": [r.to_json() for r in run.replacements],
        "final": final,
    }


def _hardware_summary(run: _Outcome) -> dict[str, Any] | None:
    if run.hardware is None:
        return None
    link: HardwareLink = run.hardware["link"]
    return {
        "mode": run.hardware["mode"],
        "endpoints": run.hardware["endpoints"],
        "lost": dict(link.lost),
        "proxies": {
            d: {
                k: run.proxy_status.get(d, link.states[d]).get(k)
                for k in ("seq", "received", "rejected", "executed", "failed")
            }
            for d in link.devices
            if d in link.states
        },
        "execution": None
        if run.execution is None
        else {k: v for k, v in run.execution.items() if k != "steps"},
    }
