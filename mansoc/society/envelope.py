"""The conditioning envelope and its watch (the top level of the paper's Figure 1).

"The Actuation agent is indulged until the system violates the task defined conditioning
envelope, at which time, the Conditioning agent is recognized." The envelope bounds each
finger's weighted index and joint-limit weight, the grasp's task error and epsilon, and requires
an equilibrium for the current load. With a hand that senses the object (the MuJoCo hand's
``hw_hand`` states), it also bounds what is sensed: the object may slip at most ``max_slip``
(m) from where the hand took it, and no faster than ``max_slip_speed`` (m/s: a slip's onset);
every sensed contact force must keep ``|f_t| ≤ max_cone_ratio · μ f_n``; every finger of the
grasp must still touch the object (a touch missing for less than ``max_contact_loss`` s of
simulated time is a flicker of the contact, not a loss). :class:`EnvelopeWatch` is a
blackboard sink: on every write of ``fingers``, ``equilibrium``, ``task_error`` or
``hw_hand`` while Actuation holds the attention it checks the envelope and, on a violation,
interrupts — Actuation is preempted at its next await and the attention goes to Conditioning,
the switch logged with the violation as its cause. A sensed violation names no finger to
replace: the regrasp agent then aborts safely, lifting nothing. While a finger is off for a
regrasp, a sensed slip is kept in :attr:`EnvelopeWatch.slipping` for the regrasp agent, which
stops there rather than place a finger on an object that is sliding away.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mansoc.domain.equilibrium import cone_ratio
from mansoc.society.blackboard import Entry
from mansoc.society.scheduler import Scheduler
from mansoc.society.state import EquilibriumState, FingersState, SensedState, TaskErrorState

__all__ = ["Envelope", "EnvelopeWatch", "Violation"]


@dataclass(frozen=True)
class Envelope:
    """The bounds (the experiment's ``actuation.envelope``)."""

    min_index: float = 1.5e-4
    min_joint_weight: float = 0.05
    max_error: float = 1e-6
    min_epsilon: float = 0.0
    max_slip: float = 0.002  # m
    max_slip_speed: float = 0.01  # m/s
    max_cone_ratio: float = 1.0
    max_contact_loss: float = 0.05  # s a finger may sense no contact before it counts as lost
    friction: float = 0.0  # μ the sensed forces are held to (0: not checked)


@dataclass(frozen=True)
class Violation:
    """One bound that no longer holds (``finger`` is None for grasp-wide bounds)."""

    finger: str | None
    what: str
    value: float
    bound: float

    def describe(self) -> str:
        who = f"{self.finger}: " if self.finger else ""
        return f"{who}{self.what} {self.value:.3g} beyond {self.bound:.3g}"


@dataclass
class EnvelopeWatch:
    """Checks the envelope on relevant writes; interrupts Actuation on a violation."""

    config: Envelope
    scheduler: Scheduler
    # Optional: contacts that could not be replaced now (no subset without them holds).
    irreplaceable: Callable[[], list[str]] | None = None
    # Optional: told of what was sensed when it trips the envelope (the run's /log).
    log: Callable[[str], None] | None = None
    weights: dict[str, float] = field(default_factory=dict)  # finger → joint-limit weight W
    violations: list[Violation] = field(default_factory=list)
    checks: int = 0
    _fingers: FingersState | None = None
    _equilibrium: EquilibriumState | None = None
    _task: TaskErrorState | None = None
    _sensed: dict[str, Any] | None = None
    _taken: tuple[float, ...] | None = None  # where the hand took the object (sensed)
    _checked: dict[str, Any] | None = None  # the sensed state last checked, and what it found
    _sensed_found: list[Violation] = field(default_factory=list)
    _untouched: dict[str, float] = field(default_factory=dict)  # finger → when it last let go
    slipping: str | None = None  # a slip sensed while Actuation did not hold the attention

    def check(self) -> list[Violation]:
        c = self.config
        out: list[Violation] = []
        if self._fingers is not None:
            for f in self._fingers.fingers:
                if not f.reachable:
                    out.append(Violation(f.name, "reach (lost contact)", 0.0, 1.0))
                    continue
                if f.index < c.min_index:
                    out.append(Violation(f.name, "weighted index", f.index, c.min_index))
                w = self.weights.get(f.name)
                if w is not None and w < c.min_joint_weight:
                    out.append(Violation(f.name, "joint-limit weight", w, c.min_joint_weight))
        if self.irreplaceable is not None and self._equilibrium is not None:
            for name in self.irreplaceable():
                out.append(Violation(None, f"partition ({name} could not be replaced)", 0, 0))
        if self._equilibrium is not None and not self._equilibrium.feasible:
            out.append(Violation(None, "equilibrium (not in force closure for this load)", 0, 0))
        out += self._sensed_violations()
        if self._task is not None:
            if self._task.error > c.max_error:
                out.append(Violation(None, "task error", self._task.error, c.max_error))
            if self._task.epsilon is not None and self._task.epsilon < c.min_epsilon:
                out.append(Violation(None, "epsilon", self._task.epsilon, c.min_epsilon))
        return out

    def _sensed_violations(self) -> list[Violation]:
        state, c = self._sensed, self.config
        if state is None or not state.get("released") or state.get("object_pose") is None:
            return []
        if self._checked is state:  # the same sample, checked already (another key's write)
            return self._sensed_found
        self._checked = state
        out: list[Violation] = []
        position = tuple(float(x) for x in state["object_pose"]["position"])
        if self._taken is None:
            self._taken = position
        slip = math.dist(position, self._taken)
        if slip > c.max_slip:
            out.append(Violation(None, "sensed slip (mm)", 1e3 * slip, 1e3 * c.max_slip))
        twist = state.get("object_twist") or [0.0] * 6
        speed = math.hypot(*(float(x) for x in twist[:3]))
        if speed > c.max_slip_speed:
            out.append(
                Violation(None, "sensed slip speed (mm/s)", 1e3 * speed, 1e3 * c.max_slip_speed)
            )
        touches = state.get("touch") or {}
        held = {name: t for name, t in touches.items() if t is not None}
        now = float(state.get("sim_time", state.get("t", 0.0)))
        for name, t in touches.items():
            if t is not None:
                self._untouched.pop(name, None)
                continue
            since = self._untouched.setdefault(name, now)
            if now - since >= c.max_contact_loss:
                out.append(
                    Violation(
                        None,
                        f"sensed contact of {name} lost (ms)",
                        1e3 * (now - since),
                        1e3 * c.max_contact_loss,
                    )
                )
        if c.friction > 0:
            for name, t in held.items():
                r = cone_ratio(t["force"], t["normal"], c.friction)
                if r > c.max_cone_ratio:
                    out.append(Violation(None, f"sensed cone ratio of {name}", r, c.max_cone_ratio))
        self._sensed_found = out
        return out

    def __call__(self, entry: Entry) -> None:
        if entry.key == "hw_hand":
            sensed: SensedState = entry.value
            if "object_pose" not in sensed.data:
                return
            self._sensed = sensed.data
            if not self._sensed.get("released"):
                return
        elif entry.key == "fingers":
            self._fingers = entry.value
        elif entry.key == "equilibrium":
            self._equilibrium = entry.value
        elif entry.key == "task_error":
            self._task = entry.value
        else:
            return
        if not self.scheduler.has_attention("actuation"):
            self._untouched.clear()  # a finger lifted for a regrasp is not a contact lost
            if entry.key == "hw_hand" and self.slipping is None:
                # While a finger is off, the object may still slip: the regrasp agent asks.
                moving = [v for v in self._sensed_violations() if v.what.startswith("sensed slip")]
                if moving:
                    self.slipping = "; ".join(v.describe() for v in moving)
            return
        self.checks += 1
        found = self.check()
        if found:
            self.violations = found
            cause = "envelope violated: " + "; ".join(v.describe() for v in found)
            felt = [v for v in found if v.what.startswith("sensed")]
            if felt and self.log is not None:
                self.log("sensed: " + "; ".join(v.describe() for v in felt))
            self.scheduler.interrupt(cause, to="conditioning")
