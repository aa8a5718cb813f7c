"""The Actuation agent and its Equilibrium and Displacement Prerogatives (docs/scenarios.md).

The Actuation agent holds the object with the conditioned grasp and moves it: ``hold`` keeps it
still against its weight for a number of control steps; ``rotate`` turns it about its own axis
by a target angle, a step at a time. Each step it commands the motion (``actuation``), the
Displacement Prerogative works out the finger joints that follow the contacts — ``θ̇ = J⁺ v +
(I − J⁺J) ∇index``, then Newton steps onto the contact — and the Equilibrium Prerogative the grip
forces for the load (gravity, which turns in the object frame as the object turns) and the
joint torques ``τ = Jᵀ f``. Actuation is indulged until the envelope watch interrupts it; it
stops at its next await, sends nothing more, and resumes when Conditioning hands the attention
back. With a hand that senses the object, a rotation ends when the object has made the turn as
sensed, not only as planned.

The object turning by ``φ`` about its z axis is, in the object frame, the hand frame turning by
``−φ`` about it: ``T_O_H(φ) = Rz(−φ) T_O_H(0)``; the contacts stay where they are on the object.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mansoc.domain.displacement import hand_step
from mansoc.domain.equilibrium import (
    EquilibriumResult,
    GripProgram,
    GripSolver,
    cone_violations,
    scaled_wrench,
)
from mansoc.domain.geometry import Transform, axis_rotation
from mansoc.domain.grasp import ContactSystem
from mansoc.domain.hand import joint_torques
from mansoc.society.agent import Agent, AgentBase, AgentState, StatusSink
from mansoc.society.agents.context import ConditioningMemo, ConditioningModels
from mansoc.society.blackboard import Blackboard
from mansoc.society.clock import ControlClock
from mansoc.society.scheduler import Preempted, Scheduler
from mansoc.society.state import (
    ACTUATION,
    CONTACTS,
    EQUILIBRIUM,
    FINGERS,
    HAND_FRAME,
    ActuationState,
    ContactForce,
    ContactsState,
    EquilibriumState,
    FingersState,
    FingerState,
    HandFrameState,
)

if TYPE_CHECKING:  # sensing builds on this module's frame_state
    from mansoc.society.agents.sensing import Sensing

__all__ = [
    "ActuationAgent",
    "ActuationOutcome",
    "DisplacementPrerogative",
    "EquilibriumPrerogative",
    "contact_forces",
    "frame_state",
    "gravity_at",
]


def frame_state(
    frame: Transform, iteration: int, label: str, quaternion_xyzw: list[float] | None = None
) -> HandFrameState:
    """The ``hand_frame`` entry of ``frame`` (its quaternion given, where the caller has it)."""
    if quaternion_xyzw is None:
        quaternion_xyzw = [float(x) for x in frame.quaternion_xyzw]
    return HandFrameState(
        iteration=iteration,
        position=[float(x) for x in frame.translation],
        quaternion_xyzw=list(quaternion_xyzw),
        displacement=label,
    )


def contact_forces(
    names: Sequence[str], eq: EquilibriumResult, normals: np.ndarray, friction: float
) -> list[ContactForce]:
    """Each contact's grip force of an equilibrium, with its friction-cone margin."""
    margins = -cone_violations(eq.forces, normals, friction)
    return [
        ContactForce(
            name=name,
            force=eq.forces[n].tolist(),
            normal=normals[n].tolist(),
            normal_force=float(eq.normal_forces[n]),
            cone_margin=float(margins[n]),
        )
        for n, name in enumerate(names)
    ]


def gravity_at(g0: np.ndarray, angle: float) -> np.ndarray:
    """Gravity in the object frame once the object has turned by ``angle`` about its z axis."""
    if angle == 0.0:  # a hold's, at every step
        return np.array(g0, dtype=float)
    return np.asarray(axis_rotation(2, -angle) @ g0, dtype=float)


@dataclass(frozen=True)
class DisplacementResult:
    reachable: bool
    indices: dict[str, float]
    weights: dict[str, float]


class DisplacementPrerogative(Agent[tuple[int, float], DisplacementResult]):
    """Finger joint rates (and the hand frame's relative motion) for a commanded object motion."""

    name = "displacement"
    priority = 2
    reads = frozenset({"contacts", "hand_frame", "fingers", "actuation"})
    writes = frozenset({"hand_frame", "fingers"})
    null_gain = 0.02  # rad of self-motion per step toward a better index, at most
    recentre_step = 0.0002  # m the object is carried back toward its place, at most, per step

    def __init__(
        self,
        board: Blackboard,
        scheduler: Scheduler,
        models: ConditioningModels,
        memo: ConditioningMemo | None = None,
        **kwargs: object,
    ) -> None:
        super().__init__(board, scheduler, resources=("fingers",), **kwargs)  # type: ignore[arg-type]
        self.models = models
        self.memo = memo if memo is not None else ConditioningMemo()
        self.weights: dict[str, float] = {}
        # With a hand that senses the object: where the hand frame would be had the object not
        # drifted (the turn in degrees → T_O_H); each step moves the object back toward it.
        self.nominal: Callable[[float], Transform | None] | None = None
        self._quaternion: tuple[bytes, list[float]] | None = None

    def _recentred(self, frame: Transform) -> Transform:
        """``frame`` with its origin moved at most :attr:`recentre_step` toward the nominal
        one: the fingers carry the drifted object back as they turn it."""
        assert self.nominal is not None
        act: ActuationState | None = self.bb.read(ACTUATION)
        nominal = self.nominal(0.0 if act is None else act.angle_deg)
        if nominal is None:
            return frame
        gap = nominal.translation - frame.translation
        dist = float(np.linalg.norm(gap))
        if dist <= 1e-12:
            return frame
        move = gap * min(1.0, self.recentre_step / dist)
        return Transform.unchecked(frame.rotation, frame.translation + move)

    def _frame_state(self, frame: Transform, step: int) -> HandFrameState:
        """:func:`frame_state` of the turned frame; its quaternion worked out again only when
        the rotation changed (a hold's never does; scipy's conversion is ~20 µs)."""
        key = frame.rotation.tobytes()
        if self._quaternion is None or self._quaternion[0] != key:
            self._quaternion = (key, [float(x) for x in frame.quaternion_xyzw])
        return frame_state(frame, step, "object turned", self._quaternion[1])

    async def handle(self, request: tuple[int, float]) -> DisplacementResult:
        step, dphi = request
        hand = self.models.hand
        assert hand is not None
        contacts: ContactsState = self.bb.need(CONTACTS)
        fingers: FingersState = self.bb.need(FINGERS)
        frame = self.memo.frame_of(self.bb.need(HAND_FRAME))
        new_frame = Transform.about_axis(2, -dphi) @ frame if dphi else frame
        if self.nominal is not None:
            new_frame = self._recentred(new_frame)
        known = {f.name: f for f in fingers.fingers if f.joints is not None and f.tip is not None}
        moving = [
            (c.finger, c.name)
            for c in contacts.contacts
            if c.finger is not None and c.finger in known
        ]
        names = [name for name, _ in moving]
        # The contacts stay where they are on the object, so each fingertip stays where it is
        # in the object frame: on the virtual object where conditioning placed it, or where the
        # hand sensed it. One pass for the whole hand (kernels: one compiled call).
        taken = hand_step(
            hand,
            names,
            new_frame,
            np.array([known[name].tip for name in names], dtype=float),
            np.array([known[name].joints for name in names], dtype=float),
            self.null_gain,
        )
        good = ((taken.residuals < 1e-6) & taken.within).tolist()
        indices_n, weights_n = taken.indices.tolist(), taken.weights.tolist()
        joints_n, points_n = taken.joints.tolist(), taken.points.tolist()
        out: list[FingerState] = []
        indices: dict[str, float] = {}
        for n, (name, contact) in enumerate(moving):
            ok = bool(good[n])
            self.weights[name] = weights_n[n]
            indices[name] = index = indices_n[n] if ok else 0.0
            out.append(
                FingerState(
                    name=name,
                    contact=contact,
                    reachable=ok,
                    joints=joints_n[n],
                    index=index,
                    tip=points_n[n][-1],
                    points=points_n[n],
                )
            )
        written = self._frame_state(new_frame, step)
        self.memo.frame_written(written, new_frame)
        self.bb.write(HAND_FRAME, written)
        self.bb.write(FINGERS, FingersState(iteration=step, fingers=out))
        return DisplacementResult(all(good), indices, dict(self.weights))


class EquilibriumPrerogative(Agent[int, EquilibriumState]):
    """Grip forces for the current load, and the fingers' joint torques."""

    name = "equilibrium"
    priority = 2
    reads = frozenset({"contacts", "hand_frame", "fingers", "actuation"})
    writes = frozenset({"equilibrium"})

    def __init__(
        self,
        board: Blackboard,
        scheduler: Scheduler,
        models: ConditioningModels,
        mass: float,
        gravity: np.ndarray,
        min_grip: float,
        memo: ConditioningMemo | None = None,
        cone_margin: float = 0.0,
        **kwargs: object,
    ) -> None:
        super().__init__(board, scheduler, **kwargs)  # type: ignore[arg-type]
        self.models = models
        self.memo = memo if memo is not None else ConditioningMemo()
        self.mass = mass
        self.g0 = np.asarray(gravity, dtype=float)
        self.min_grip = min_grip
        self.cone_margin = cone_margin  # fraction of μ every grip force keeps inside its cone
        self._grip: tuple[tuple[tuple[float, float], ...], ContactSystem, GripSolver] | None = None
        self._forces: tuple[EquilibriumResult, list[str], list[ContactForce]] | None = None

    def grip_for(self, contacts: ContactsState) -> tuple[ContactSystem, GripSolver]:
        """The contact system and its warm-started grip LP, rebuilt only when a contact moves."""
        key = tuple((c.u, c.v) for c in contacts.contacts)
        if self._grip is None or self._grip[0] != key:
            cs = self.memo.contacts_from(self.models, contacts)
            wrenches, forces = cs.grip_columns(self.cone_margin)
            program = GripProgram.build(wrenches, forces, cs.frame.n, self.min_grip)
            self._grip = (key, cs, GripSolver(program))
        return self._grip[1], self._grip[2]

    def _contact_forces(
        self, contacts: ContactsState, eq: EquilibriumResult, cs: ContactSystem, mu: float
    ) -> list[ContactForce]:
        """:func:`contact_forces`, kept while the grip and its contacts are the same ones."""
        names = [c.name for c in contacts.contacts]
        if self._forces is None or self._forces[0] is not eq or self._forces[1] != names:
            self._forces = (eq, names, contact_forces(names, eq, cs.frame.n, mu))
        return list(self._forces[2])

    def _solve(self) -> tuple[ContactsState, ContactSystem, np.ndarray, EquilibriumResult]:
        """The grip LP for the board's contacts and the load at the actuation's angle."""
        contacts: ContactsState = self.bb.need(CONTACTS)
        act: ActuationState | None = self.bb.read(ACTUATION)
        angle = math.radians(act.angle_deg) if act is not None else 0.0
        cs, grip = self.grip_for(contacts)
        weight = self.mass * gravity_at(self.g0, angle)
        external = scaled_wrench(weight, np.zeros(3), self.models.obj.torque_scale)
        return contacts, cs, external, grip.solve(external)

    def grips(self) -> dict[str, list[float]]:
        """The grip force of each contact (object frame) for the board's contacts and load,
        written nowhere (empty when no grip holds the load): what the whole grasp is sent when
        a replaced finger is down or a tried one is put back."""
        contacts, cs, _, eq = self._solve()
        if not eq.feasible:
            return {}
        mu = self.models.obj.contact_model.friction
        return {c.name: c.force for c in self._contact_forces(contacts, eq, cs, mu)}

    async def handle(self, request: int) -> EquilibriumState:
        m = self.models
        contacts, cs, external, eq = self._solve()
        mu = m.obj.contact_model.friction
        torques: dict[str, list[float]] = {}
        if eq.feasible and m.hand is not None:
            fingers: FingersState = self.bb.need(FINGERS)
            frame = self.memo.frame_of(self.bb.need(HAND_FRAME))
            joints = {f.name: f.joints for f in fingers.fingers if f.joints is not None}
            held = [(i, c.finger) for i, c in enumerate(contacts.contacts) if c.finger in joints]
            names = [name for _, name in held]
            tau = joint_torques(
                m.hand,
                names,
                frame,
                [joints[name] for name in names],
                eq.forces[[i for i, _ in held]],
            )
            torques = dict(zip(names, tau.tolist(), strict=True))
        state = EquilibriumState(
            step=request,
            feasible=eq.feasible,
            message=eq.message,
            external=[float(x) for x in external],
            max_intensity=eq.max_intensity if eq.feasible else -1.0,
            contacts=self._contact_forces(contacts, eq, cs, mu),
            torques=torques,
        )
        self.bb.write(EQUILIBRIUM, state)
        return state


@dataclass(frozen=True)
class ActuationOutcome:
    status: str
    reason: str
    steps: int
    angle_deg: float


class ActuationAgent(AgentBase):
    """Indulged until the envelope is violated; resumes when Conditioning hands back."""

    name = "actuation"
    priority = 2
    reads = frozenset({"fingers"})
    writes = frozenset({"actuation"})

    def __init__(
        self,
        board: Blackboard,
        scheduler: Scheduler,
        *,
        motion: str,
        angle_deg: float,
        step_deg: float,
        hold_steps: int,
        displacement: DisplacementPrerogative,
        equilibrium: EquilibriumPrerogative,
        status_sink: StatusSink | None = None,
        hold_s: float | None = None,
        clock: ControlClock | None = None,
    ) -> None:
        super().__init__(board, scheduler, resources=("hand", "arm"), status_sink=status_sink)
        self.clock = clock  # a control loop at a fixed rate (None: as fast as it goes)
        self.motion = motion
        self.target = angle_deg if motion == "rotate" else 0.0
        self.step_deg = math.copysign(step_deg, self.target) if self.target else 0.0
        self.hold_steps = hold_steps
        self.hold_s = hold_s  # hold: for this long (s) from the first step, instead of steps
        # Since when (the clock, its time) a hold has held: a hold's duration is the hand's own
        # time where the hand tells it — a simulation may run behind the wall's.
        self._held_since: tuple[str, float] | None = None
        self.displacement = displacement
        self.equilibrium = equilibrium
        self.angle_deg = 0.0
        self.preemptions = 0
        # With hardware: sends the fingers' new sites to the hand every ``track_every`` steps.
        # A hold streams them (its set-points are corrections: the loop keeps its own rate) and
        # waits for the last; a rotation waits for each (the hand follows, step by step, the
        # turn it is planned to make: the planner never runs ahead of the object).
        self.track: Callable[[bool], Awaitable[None]] | None = None
        self.track_every = 5
        # With a hand that senses the object: a rotation goes on by what the object lacks of
        # the target (and this margin, °), at most ``top_ups`` more times.
        self.top_ups, self.turn_margin_deg = 20, 0.1
        self._topped = 0
        self._gripping = False
        # With a hand that reports what it senses: the plan is rebased on it.
        self.sensing: Sensing | None = None
        self.log: Callable[[str], None] | None = None  # told of a real-time priority refused

    def _now(self) -> tuple[str, float]:
        """The hand's time where it tells it (a simulated hand's clock), else the wall's."""
        t = None if self.sensing is None else self.sensing.hand_time()
        return ("wall", time.monotonic()) if t is None else ("hand", t)

    def _done(self) -> bool:
        if self.motion == "rotate":
            return abs(self.angle_deg) >= abs(self.target) - 1e-9
        if self.hold_s is not None:
            clock, now = self._now()
            if self._held_since is None or self._held_since[0] != clock:
                self._held_since = (clock, now) if self.steps else None
                return False
            return now - self._held_since[1] >= self.hold_s
        return self.steps >= self.hold_steps

    def _top_up(self) -> bool:
        """A rotation with a hand that senses the object is done when the object has turned:
        the planned turn done, the object — its fingertips compliant — may lag it by a few
        hundredths of a degree; the angle is then set back by the shortfall, so the loop goes
        on by it (at most :attr:`top_ups` times) until the sensed turn is past the target by
        :attr:`turn_margin_deg` (the object settles by ~0.05° as the fixture lets it go, which
        a turn counted from the release does not see). Whether it set the angle back."""
        if self.motion != "rotate" or self.sensing is None or self._topped >= self.top_ups:
            return False
        sensed = self.sensing.sensed_turn(self.angle_deg)
        if sensed is None:
            return False
        sign = math.copysign(1.0, self.target)
        shortfall = abs(self.target) + self.turn_margin_deg - sign * sensed
        if shortfall <= 0.0:
            return False
        self._topped += 1
        self.angle_deg = self.target - sign * shortfall
        return True

    def _command(self, joints: dict[str, list[float]]) -> None:
        self.bb.write(
            ACTUATION,
            ActuationState(
                step=self.steps,
                motion=self.motion,
                angle_deg=self.angle_deg,
                target_deg=self.target,
                joints=joints,
            ),
        )

    async def run(self) -> ActuationOutcome:
        while not self._done() or self._top_up():
            await self.scheduler.attention(self.name)
            self.set_state(AgentState.WORKING)
            if self.sensing is not None:
                if not self._gripping:
                    self.sensing.rebase(self.angle_deg)
                turn = self.sensing.take_turn()
                if turn is not None:  # the turn as the object made it, not as planned
                    self.angle_deg = turn
            try:
                if self.track is not None and not self._gripping:
                    # The hand takes the load as planned before anything moves: a simulated
                    # hand lets the object go from its fixture on this grip.
                    await self.equilibrium.ask(self.steps)
                    await self.track(True)
                    self._gripping = True
                if self.clock is not None:
                    self.clock.restart()  # the loop was away (or is starting): no catching up
                paced = (
                    contextlib.nullcontext() if self.clock is None else self.clock.paced(self.log)
                )
                with paced:
                    while not self._done():
                        if self.clock is not None:
                            await self.clock.tick()
                        await self.scheduler.step(self.name)
                        self.steps += 1
                        remaining = self.target - self.angle_deg
                        dphi = self.step_deg if abs(self.step_deg) <= abs(remaining) else remaining
                        self.angle_deg += dphi
                        fingers: FingersState = self.bb.need(FINGERS)
                        self._command({f.name: f.joints for f in fingers.fingers if f.joints})
                        await self.displacement.ask((self.steps, math.radians(dphi)))
                        # The grip for this step's state is worked out even if the step has just
                        # left the envelope: every state the object passes through has its forces.
                        await self.equilibrium.ask(self.steps)
                        await self.scheduler.checkpoint(self.name)
                        if self.track is not None and (
                            self.steps % self.track_every == 0 or self._done()
                        ):
                            await self.track(self._done() or self.motion != "hold")
            except Preempted:
                self.preemptions += 1
                self.set_state(AgentState.PREEMPTED)
                continue
        # Preempted by the last step: the replacement under way finishes before the end.
        await self.scheduler.attention(self.name)
        self.set_state(AgentState.DONE)
        what = (
            f"rotated the object by {self.angle_deg:.1f}°"
            if self.motion == "rotate"
            else f"held the object for {self.steps} steps"
        )
        self.scheduler.grant(None, f"actuation completed: {what}")
        return ActuationOutcome("completed", what, self.steps, self.angle_deg)
