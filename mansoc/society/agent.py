"""The agent base: a named asyncio task with a priority, resources and declared blackboard access.

Agents are Minsky's: each has a private agenda (its ``handle`` of a request) and contends for
resources (the hand frame, each finger, the arm). A prerogative agent serves requests from the
agent above it: :meth:`Agent.ask` puts a request in the agent's inbox and awaits the answer,
while the agent's own task (:meth:`Agent.serve`) takes requests one at a time. Each step
publishes the agent's status (state, attention, step count, last error) to the status sink:
at once when it says more than a new step count, otherwise at most every ``STATUS_PERIOD``
seconds with the latest count (a timer sends it when no step follows, and the task sends it
when it ends), so a prerogative asked a thousand times a second does not build a thousand
statuses a second for a sink that could show twenty.
"""

from __future__ import annotations

import asyncio
import functools
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import ClassVar, Generic, TypeVar

from mansoc.society.blackboard import AgentView, Blackboard
from mansoc.society.messages import AgentState, AgentStatus
from mansoc.society.scheduler import Scheduler

__all__ = ["STATUS_PERIOD", "Agent", "AgentBase", "AgentState", "AgentStatus", "StatusSink"]

STATUS_PERIOD = 0.05  # s: a status that only counts more steps goes out at most at 20 Hz

Req = TypeVar("Req")
Res = TypeVar("Res")

StatusSink = Callable[[AgentStatus], None]


class AgentBase:
    """Every agent's shape: a name, a priority, the resources it needs, its declared blackboard
    access (``reads``, ``writes``: its view ``self.bb``), the attention it acts under
    (``attention``; by default its own name), an :class:`AgentState`, a step count and its last
    error — and its status, published on every change (:meth:`set_state`, :meth:`stepped`); a
    status that only counts more steps goes out at most every ``STATUS_PERIOD``."""

    name: ClassVar[str]
    priority: ClassVar[int] = 0
    reads: ClassVar[frozenset[str]] = frozenset()
    writes: ClassVar[frozenset[str]] = frozenset()
    attention: ClassVar[tuple[str, ...]] = ()  # the attention it acts under; () its own name

    def __init__(
        self,
        board: Blackboard,
        scheduler: Scheduler,
        *,
        resources: tuple[str, ...] = (),
        status_sink: StatusSink | None = None,
    ) -> None:
        self.bb: AgentView = board.view(self.name, reads=self.reads, writes=self.writes)
        self.scheduler = scheduler
        self.resources = resources
        self.steps = 0
        self.state = AgentState.IDLE
        self.last_error: str | None = None
        self._status_sink = status_sink
        self._status_sent: tuple[str, bool, str | None] | None = None  # beyond its count
        self._status_due = 0.0  # monotonic time after which a new count alone goes out
        self._status_timer: asyncio.TimerHandle | None = None

    def has_attention(self) -> bool:
        return any(self.scheduler.has_attention(a) for a in self.attention or (self.name,))

    def status(self) -> AgentStatus:
        return AgentStatus(
            name=self.name,
            state=self.state,
            has_attention=self.has_attention(),
            steps=self.steps,
            priority=self.priority,
            resources=self.resources,
            last_error=self.last_error,
        )

    def set_state(self, state: AgentState, error: str | None = None) -> None:
        """Enter ``state`` (with ``error`` when it failed) and say so."""
        self.state = state
        if error is not None:
            self.last_error = error
        self.publish_status()

    def publish_status(self) -> None:
        """Send the status now."""
        if self._status_sink is None:
            return
        if self._status_timer is not None:
            self._status_timer.cancel()
            self._status_timer = None
        status = self.status()
        self._status_sent = (status.state, status.has_attention, status.last_error)
        self._status_due = time.monotonic() + STATUS_PERIOD
        self._status_sink(status)

    def stepped(self) -> None:
        """After a step: the status at once if it says more than the count, else when due."""
        if self._status_sink is None:
            return
        beyond = (self.state, self.has_attention(), self.last_error)
        if beyond != self._status_sent:
            self.publish_status()
        elif self._status_timer is None:  # else the timer already sends the latest
            wait = self._status_due - time.monotonic()
            if wait <= 0:
                self.publish_status()
            else:
                loop = asyncio.get_running_loop()
                self._status_timer = loop.call_later(wait, self.publish_status)

    def flush_status(self) -> None:
        """The last count, not left to a timer (the agent's task is ending)."""
        if self._status_timer is not None:
            self.publish_status()


class Agent(AgentBase, ABC, Generic[Req, Res]):
    """A prerogative: an agent that serves requests from the agent above it, one at a time."""

    @functools.cached_property
    def _inbox(self) -> asyncio.Queue[tuple[Req, asyncio.Future[Res]]]:
        return asyncio.Queue()

    async def ask(self, request: Req) -> Res:
        """Ask this agent for one step; resolves with its answer (or its exception)."""
        fut: asyncio.Future[Res] = asyncio.get_running_loop().create_future()
        await self._inbox.put((request, fut))
        return await fut

    async def serve(self) -> None:
        """The agent's task: take requests one at a time, forever (until cancelled)."""
        self.publish_status()
        try:
            while True:
                request, fut = await self._inbox.get()
                self.state = AgentState.WORKING
                try:
                    result = await self.handle(request)
                except asyncio.CancelledError:
                    fut.cancel()
                    raise
                except Exception as exc:
                    self.set_state(AgentState.FAILED, f"{type(exc).__name__}: {exc}")
                    if not fut.done():
                        fut.set_exception(exc)
                    raise
                self.steps += 1
                self.state = AgentState.IDLE
                if not fut.done():
                    fut.set_result(result)
                self.stepped()
        finally:
            self.flush_status()

    @abstractmethod
    async def handle(self, request: Req) -> Res:
        """One step of this agent's prerogative."""
