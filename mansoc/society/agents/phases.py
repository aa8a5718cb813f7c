"""The run's top-level agent: it recognises Conditioning, then Actuation, and halts on a fault.

The paper's society has, above Conditioning and Actuation, the level that decides which of them
holds the attention. :class:`PhaseAgent` is that level for one run: it grants the attention to
Conditioning; when Conditioning ends it lets an executor (the hardware session, when there is
one) execute the planned grasp under the ``execution`` attention; then, if the task asks for
actuation, it arms the regrasp agent and grants the attention to Actuation. A fault (a proxy
lost) calls :meth:`PhaseAgent.fault`: the attention is interrupted to ``halt``, where this agent
stops the society with :class:`SafeHalt` — nothing more is commanded.

It knows nothing of the bus or the journal: the executor, the log and the phase hook are given
to it (``on_phase`` is told ``"conditioning"`` as planning starts and ``"conditioned"`` when it
ends, so the journal can batch planning records and flush them into the planning time).
"""

from __future__ import annotations

import time
from collections.abc import Awaitable, Callable, Coroutine
from dataclasses import dataclass
from typing import Any

from mansoc.errors import MansocError
from mansoc.society.agent import AgentBase, AgentState, StatusSink
from mansoc.society.agents.actuation import ActuationAgent, ActuationOutcome
from mansoc.society.agents.conditioning import ConditioningAgent, ConditioningOutcome
from mansoc.society.agents.regrasp import RegraspAgent, RegraspImpossible, Replacement
from mansoc.society.blackboard import Blackboard
from mansoc.society.messages import LogLevel
from mansoc.society.scheduler import Scheduler, SupervisorResult, supervise
from mansoc.society.state import CONTACTS, FINGERS

__all__ = ["EXECUTABLE", "Log", "Motion", "PhaseAgent", "SafeHalt"]

EXECUTABLE = frozenset({"satisfied", "converged", "iteration_limit"})
"""Conditioning outcomes whose grasp is executed."""

Log = Callable[[LogLevel, str, str], None]  # level, source, text
Executor = Callable[[ConditioningOutcome], Awaitable[bool]]  # True: the grasp was executed
Helpers = list[tuple[str, Coroutine[Any, Any, Any]]]


class SafeHalt(MansocError):
    """The run was halted safely (a hardware fault): every agent stops, nothing more is sent."""


@dataclass(frozen=True)
class Motion:
    """What Actuation is asked to do, for the attention's cause: ``hold`` or ``rotate``."""

    motion: str
    angle_deg: float = 0.0

    def describe(self) -> str:
        return self.motion + (f" {self.angle_deg:g}°" if self.motion == "rotate" else "")


class PhaseAgent(AgentBase):
    """Conditioning → execution → Actuation, and the halt (see the module doc)."""

    name = "phases"
    priority = 4
    reads = frozenset({"contacts", "fingers"})
    attention = ("execution", "halt")

    def __init__(
        self,
        board: Blackboard,
        scheduler: Scheduler,
        conditioning: ConditioningAgent,
        *,
        actuation: ActuationAgent | None = None,
        regrasp: RegraspAgent | None = None,
        motion: Motion | None = None,
        log: Log | None = None,
        on_phase: Callable[[str], None] | None = None,
        status_sink: StatusSink | None = None,
    ) -> None:
        super().__init__(board, scheduler, resources=("attention",), status_sink=status_sink)
        self.conditioning = conditioning
        self.actuation = actuation
        self.regrasp = regrasp
        self.motion = motion
        self.executor: Executor | None = None
        self._log = log or (lambda level, source, text: None)
        self._on_phase = on_phase or (lambda phase: None)
        self.aborted: str | None = None
        self.interrupted: str | None = None  # stopped by the user (SIGINT, SIGTERM)
        self.conditioning_s = 0.0
        self.actuation_outcome: ActuationOutcome | None = None
        self.replacements: list[Replacement] = []
        self.preemptions = 0
        self._halt_logged = False
        self._t0 = 0.0

    def refuse(self, reason: str) -> None:
        """The run cannot start (hardware never came up): nothing will run."""
        if self.aborted is None:
            self.aborted = reason

    def fault(self, reason: str) -> bool:
        """A fault mid-run: the attention goes to the halt. True if it is the run's first stop
        (after the user's interrupt, a proxy going away is the stop's doing, not a fault)."""
        if self.stopped is not None:
            return False
        self.aborted = reason
        self.scheduler.interrupt(reason, to="halt")
        return True

    def interrupt(self, reason: str) -> bool:
        """The user stops the run: the attention goes to the halt (before the society runs:
        it never starts). True if it is the first stop (a fault or an earlier interrupt keeps
        its own reason)."""
        if self.stopped is not None:
            return False
        self.interrupted = reason
        if self._t0 > 0.0:
            self.scheduler.interrupt(reason, to="halt")
        return True

    @property
    def stopped(self) -> str | None:
        """Why the run was stopped before its phases ended (a fault or the user), or None."""
        return self.aborted or self.interrupted

    async def run(self, helpers: Helpers) -> SupervisorResult:
        """Run the society: this agent's phases under the supervisor, with ``helpers`` (the
        prerogatives' serving tasks and the io's) alongside, until the phases end."""
        if self.stopped is not None:
            for _, coro in helpers:
                coro.close()
            return SupervisorResult("ok")
        self.scheduler.grant("conditioning", "run started: conditioning the grasp")
        self._t0 = time.perf_counter()
        self.set_state(AgentState.WORKING)
        sup = await supervise(("conditioning", self._phases()), [*helpers, ("halt", self._halt())])
        if self.scheduler.holder == "halt":  # the society may end before the halt starts
            self.scheduler.settle()
            self._logged_halt()
        if self.conditioning_s == 0.0:  # it never finished: the time until the run ended
            self.conditioning_s = time.perf_counter() - self._t0
        if self.regrasp is not None:
            self.replacements = list(self.regrasp.replacements)
        if self.actuation is not None:
            self.preemptions = self.actuation.preemptions
        if isinstance(sup.exception, RegraspImpossible) and self.stopped is None:
            self.aborted = f"regrasp impossible: {sup.exception}"
            self._log("error", "regrasp", self.aborted)
        self.set_state(AgentState.DONE, self.stopped)
        return sup

    async def _phases(self) -> None:
        cond = self.conditioning
        self._on_phase("conditioning")
        outcome = await cond.run()
        self._on_phase("conditioned")
        # The Conditioning agent alone, from taking the attention (as outcome.wall_s)
        self.conditioning_s = time.perf_counter() - (cond.started or self._t0)
        executed = await self._execute(outcome)
        if self.actuation is None or self.stopped is not None or not executed:
            return
        off = self._off_contact()
        if off:
            self.aborted = (
                f"the conditioned grasp leaves {', '.join(off)} off its contact: not actuated"
            )
            self._log("error", "actuation", self.aborted)
            return
        if outcome.status == "iteration_limit":
            self._log("warning", "actuation", "conditioning stopped at its limit")
        assert self.regrasp is not None
        assert self.motion is not None
        self.regrasp.arm()
        self.scheduler.grant(
            "actuation",
            f"conditioned grasp ({outcome.status}): actuation, {self.motion.describe()}",
        )
        self.actuation_outcome = await self.actuation.run()

    def _off_contact(self) -> list[str]:
        """The fingers of the grasp that do not reach their contacts."""
        contacts, fingers = self.bb.read(CONTACTS), self.bb.read(FINGERS)
        if contacts is None or fingers is None:
            return []
        on = {f.name for f in fingers.fingers if f.reachable and f.joints is not None}
        return [c.finger for c in contacts.contacts if c.finger is not None and c.finger not in on]

    async def _execute(self, outcome: ConditioningOutcome) -> bool:
        """Execute the conditioned grasp (with an executor); whether it went well."""
        if self.executor is None or outcome.status not in EXECUTABLE:
            return True
        if self.conditioning.hand is None:
            self._log("info", "execution", "no hand: nothing to execute")
            return True
        self.scheduler.grant("execution", f"conditioning {outcome.status}: executing the grasp")
        await self.scheduler.attention("execution")
        self.stepped()
        ok = await self.executor(outcome)
        self.steps += 1
        self.scheduler.grant(None, "grasp executed" if ok else "execution failed")
        self.stepped()
        return ok

    async def _halt(self) -> None:
        await self.scheduler.attention("halt")
        self.set_state(AgentState.DONE, self.stopped)
        self._logged_halt()
        # Ends the society: an agent waiting for an attention it will never get again
        # (Actuation, preempted) would otherwise wait for ever.
        raise SafeHalt(self.stopped or "halted")

    def _logged_halt(self) -> None:
        if not self._halt_logged:
            self._halt_logged = True
            self._log("warning", "halt", f"safe halt, no further commands: {self.stopped}")
