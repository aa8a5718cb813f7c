"""The Object Prerogative: migrate the free contacts over the surface to reduce the task error.

Each request is one migration step (:func:`mansoc.domain.conditioning.migrate`), limited to
what the assigned fingers can reach at the current hand frame: a hypothetical site that a
finger cannot reach on the virtual object is refused and the step shortened. Contacts without
a finger (the paper's Figures 4 and 5) migrate on the object alone. The agent owns the
``contacts`` and ``task_error`` keys.
"""

from __future__ import annotations

from dataclasses import dataclass

from mansoc.domain.conditioning import cross, migrate, task_report
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem
from mansoc.society.agent import Agent
from mansoc.society.agents.context import (
    ConditioningMemo,
    ConditioningModels,
    contacts_state,
    reach_every,
)
from mansoc.society.blackboard import Blackboard
from mansoc.society.scheduler import Scheduler
from mansoc.society.state import CONTACTS, HAND_FRAME, TASK_ERROR, HandFrameState, TaskErrorState

__all__ = ["MigrationResult", "ObjectPrerogative"]


@dataclass(frozen=True)
class MigrationResult:
    improved: bool
    error: float
    limited: bool


class ObjectPrerogative(Agent[int, MigrationResult]):
    """Seeks reachable surface positions that improve the state relative to the task."""

    name = "object"
    priority = 2
    reads = frozenset({"contacts", "task_error", "hand_frame"})
    writes = frozenset({"contacts", "task_error"})

    def __init__(
        self,
        board: Blackboard,
        scheduler: Scheduler,
        models: ConditioningModels,
        memo: ConditioningMemo | None = None,
        **kwargs: object,
    ) -> None:
        super().__init__(board, scheduler, resources=("contacts",), **kwargs)  # type: ignore[arg-type]
        self.models = models
        self.memo = memo if memo is not None else ConditioningMemo()
        self.cs: ContactSystem = models.start
        self.error = self._write(0, 0.0, 0.0, stalled=False, limited=False)

    def _write(
        self, iteration: int, gnorm: float, step: float, *, stalled: bool, limited: bool
    ) -> float:
        """Write the contacts and their task error; the error written."""
        ev = task_report(self.cs, self.models.task)
        self.bb.write(CONTACTS, contacts_state(self.models, self.cs, iteration))
        self.bb.write(
            TASK_ERROR,
            TaskErrorState(
                iteration=iteration,
                error=ev.error,
                rank=ev.rank,
                epsilon=self.cs.epsilon if stalled or iteration == 0 else None,
                residuals=[float(x) for x in ev.residual_norms2],
                gradient_norm=gnorm,
                step=step,
                stalled=stalled,
                reach_limited=limited,
            ),
        )
        return ev.error

    def _hand_frame(self) -> Transform | None:
        state: HandFrameState | None = self.bb.read(HAND_FRAME)
        if state is None:
            return self.models.hand_frame
        return self.memo.frame_of(state)

    async def handle(self, request: int) -> MigrationResult:
        iteration = request
        frame = self._hand_frame()
        moving = tuple(i for i, free in enumerate(self.models.free) if free)

        def accept(candidate: ContactSystem) -> bool:
            if frame is None:
                return True
            return reach_every(self.models, frame, candidate, moving)

        await self.scheduler.checkpoint("conditioning")
        m = self.models
        problem = (self.cs, m.task, m.free)
        step = migrate(*problem, max_step=m.object_step, accept=accept, descent=m.object_descent)
        if not step.improved:  # a sharp feature may hide a lower error beyond it
            crossing = cross(
                *problem, max_step=m.object_step, accept=accept, descent=m.object_descent
            )
            if crossing.improved:
                step = crossing
        if step.improved:
            self.cs = step.contacts
            self.error = step.error
        self._write(
            iteration,
            step.gradient_norm,
            step.step,
            stalled=not step.improved,
            limited=step.limited,
        )
        return MigrationResult(step.improved, self.error, step.limited)
