"""The Conditioning agent: focuses attention among the prerogatives by the paper's policy.

"It is the policy of the Conditioning agent to comply with the Object's Prerogative whenever
possible, and to compromise the hand's conditioning if necessary to accomplish the task." Each
iteration the Object Prerogative migrates the contacts (while it can), the Hand Prerogative
moves the hand frame — toward well-conditioned fingers before the object converges (phase
``object``), to comply with the task after (phase ``comply``) — and the Finger Prerogative
refreshes each finger's reach and index. An object migration cut short by reach is retried after
the hand has moved; the object has converged when a step fails without the hand helping, or the
task is satisfied. The run ends when the hand stalls in the compliance phase.

Outcome: ``satisfied`` (task error within tolerance), ``converged`` (no prerogative improves:
the paper's local minimum) or ``iteration_limit``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

from mansoc.society.agent import AgentBase, AgentState, StatusSink
from mansoc.society.agents.context import ConditioningModels
from mansoc.society.agents.finger import FingerPrerogative
from mansoc.society.agents.hand import HandPrerogative, HandRequest
from mansoc.society.agents.object import ObjectPrerogative
from mansoc.society.blackboard import Blackboard
from mansoc.society.scheduler import Scheduler
from mansoc.society.state import CONDITIONING, PHASE, ConditioningState, PhaseState

__all__ = ["ConditioningAgent", "ConditioningOutcome"]

PhaseName = Literal["start", "object", "comply", "done"]
Status = Literal["satisfied", "converged", "iteration_limit"]


@dataclass(frozen=True)
class ConditioningOutcome:
    status: str
    reason: str
    iterations: int
    object_converged_at: int | None
    wall_s: float  # from taking the attention to the outcome


class ConditioningAgent(AgentBase):
    """The agent above the Object, Hand and Finger Prerogatives."""

    name = "conditioning"
    priority = 3
    reads = frozenset({"task_error", "fingers", "hand_score"})
    writes = frozenset({"phase", "conditioning"})

    def __init__(
        self,
        board: Blackboard,
        scheduler: Scheduler,
        models: ConditioningModels,
        object_agent: ObjectPrerogative,
        hand_agent: HandPrerogative | None,
        finger_agent: FingerPrerogative | None,
        status_sink: StatusSink | None = None,
    ) -> None:
        super().__init__(board, scheduler, resources=("attention",), status_sink=status_sink)
        self.models = models
        self.object = object_agent
        self.hand = hand_agent
        self.finger = finger_agent
        self.outcome: ConditioningOutcome | None = None
        self.started: float | None = None  # perf_counter when it took the attention

    @property
    def iterations(self) -> int:
        """The planning iterations so far (its step count)."""
        return self.steps

    def _phase(self, iteration: int, phase: PhaseName, reason: str) -> None:
        self.bb.write(PHASE, PhaseState(iteration=iteration, phase=phase, reason=reason))

    async def run(self) -> ConditioningOutcome:
        await self.scheduler.attention(self.name)
        self.started = time.perf_counter()
        self.set_state(AgentState.WORKING)
        m = self.models
        self.bb.write(
            CONDITIONING, ConditioningState(iteration=0, status="running", reason="started")
        )
        if self.finger is not None:
            await self.finger.ask(0)
        object_converged = not any(m.free)
        converged_at: int | None = 0 if object_converged else None
        self._phase(
            0,
            "comply" if object_converged else "object",
            "no free contacts" if object_converged else "start",
        )
        stopped_by = "iteration_limit"
        reason = f"stopped after max_iterations = {m.max_iterations}"
        it = 0
        while it < m.max_iterations:
            it += 1
            self.steps = it
            await self.scheduler.step(self.name)
            self.stepped()
            obj_improved = obj_limited = False
            if not object_converged:
                res = await self.object.ask(it)
                obj_improved, obj_limited = res.improved, res.limited
            hand_improved = False
            if self.hand is not None:
                request = HandRequest(it, "comply" if object_converged else "prepare")
                hand_improved = (await self.hand.ask(request)).improved
            if self.finger is not None and (obj_improved or hand_improved):
                await self.finger.ask(it)
            if not object_converged:
                if self.object.error <= m.tolerance:
                    object_converged, why = True, "task satisfied by the contacts"
                elif not obj_improved and not (obj_limited and hand_improved):
                    object_converged = True
                    why = (
                        "reach-limited and the hand cannot help"
                        if obj_limited
                        else "no migration reduces the task error (local minimum)"
                    )
                if object_converged:
                    converged_at = it
                    self._phase(it, "comply", why)
                    if self.hand is not None:
                        self.hand.reset_steps()
                        continue
                    stopped_by, reason = "done", why
                    break
            elif not hand_improved:
                stopped_by = "done"
                reason = (
                    "the hand complies: no displacement improves"
                    if self.hand
                    else "no free contacts"
                )
                break
        error = self.object.error
        status: Status
        if error <= m.tolerance:
            status, reason = "satisfied", f"task error {error:.3g} within tolerance {m.tolerance:g}"
        elif stopped_by == "done":
            status = "converged"
        else:
            status = "iteration_limit"
        self._phase(it, "done", reason)
        self.bb.write(CONDITIONING, ConditioningState(iteration=it, status=status, reason=reason))
        wall_s = time.perf_counter() - self.started
        self.outcome = ConditioningOutcome(status, reason, it, converged_at, wall_s)
        self.scheduler.grant(None, f"conditioning {status}")
        self.set_state(AgentState.DONE)
        return self.outcome
