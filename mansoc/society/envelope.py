"""The conditioning envelope and its watch (the top level of the paper's Figure 1).

"The Actuation agent is indulged until the system violates the task defined conditioning
envelope, at which time, the Conditioning agent is recognized." The envelope bounds each
finger's weighted index and joint-limit weight, the grasp's task error and epsilon, and requires
an equilibrium for the current load. :class:`EnvelopeWatch` is a blackboard sink: on every write
of ``fingers``, ``equilibrium`` or ``task_error`` while Actuation holds the attention it checks
the envelope and, on a violation, interrupts — Actuation is preempted at its next await and the
attention goes to Conditioning, the switch logged with the violation as its cause.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from mansoc.society.blackboard import Entry
from mansoc.society.scheduler import Scheduler
from mansoc.society.state import EquilibriumState, FingersState, TaskErrorState

__all__ = ["Envelope", "EnvelopeWatch", "Violation"]


@dataclass(frozen=True)
class Envelope:
    """The bounds (the experiment's ``actuation.envelope``)."""

    min_index: float = 1.5e-4
    min_joint_weight: float = 0.05
    max_error: float = 1e-6
    min_epsilon: float = 0.0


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
    weights: dict[str, float] = field(default_factory=dict)  # finger → joint-limit weight W
    violations: list[Violation] = field(default_factory=list)
    checks: int = 0
    _fingers: FingersState | None = None
    _equilibrium: EquilibriumState | None = None
    _task: TaskErrorState | None = None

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
        if self._task is not None:
            if self._task.error > c.max_error:
                out.append(Violation(None, "task error", self._task.error, c.max_error))
            if self._task.epsilon is not None and self._task.epsilon < c.min_epsilon:
                out.append(Violation(None, "epsilon", self._task.epsilon, c.min_epsilon))
        return out

    def __call__(self, entry: Entry) -> None:
        if entry.key == "fingers":
            self._fingers = entry.value
        elif entry.key == "equilibrium":
            self._equilibrium = entry.value
        elif entry.key == "task_error":
            self._task = entry.value
        else:
            return
        if not self.scheduler.has_attention("actuation"):
            return
        self.checks += 1
        found = self.check()
        if found:
            self.violations = found
            cause = "envelope violated: " + "; ".join(v.describe() for v in found)
            self.scheduler.interrupt(cause, to="conditioning")
