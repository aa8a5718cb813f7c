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
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, TypeVar

from mansoc.society.blackboard import AgentView, Blackboard
from mansoc.society.scheduler import Scheduler

__all__ = ["STATUS_PERIOD", "Agent", "AgentStatus", "StatusSink"]

STATUS_PERIOD = 0.05  # s: a status that only counts more steps goes out at most at 20 Hz

Req = TypeVar("Req")
Res = TypeVar("Res")


@dataclass(frozen=True)
class AgentStatus:
    """What an agent publishes about itself on ``/agent/<name>``."""

    name: str
    state: str  # idle | working | done | failed
    has_attention: bool
    steps: int
    priority: int
    resources: tuple[str, ...]
    last_error: str | None

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "state": self.state,
            "has_attention": self.has_attention,
            "steps": self.steps,
            "priority": self.priority,
            "resources": list(self.resources),
            "last_error": self.last_error,
        }


StatusSink = Callable[[AgentStatus], None]


class Agent(ABC, Generic[Req, Res]):
    """Base of every agent: name, priority, resources, reads/writes, a request inbox."""

    name: ClassVar[str]
    priority: ClassVar[int] = 0
    reads: ClassVar[frozenset[str]] = frozenset()
    writes: ClassVar[frozenset[str]] = frozenset()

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
        self.state = "idle"
        self.last_error: str | None = None
        self._status_sink = status_sink
        self._status_sent: tuple[str, bool, str | None] | None = None  # beyond its count
        self._status_due = 0.0  # monotonic time after which a new count alone goes out
        self._status_timer: asyncio.TimerHandle | None = None
        self._inbox: asyncio.Queue[tuple[Req, asyncio.Future[Res]]] = asyncio.Queue()

    def status(self) -> AgentStatus:
        return AgentStatus(
            self.name,
            self.state,
            self.scheduler.has_attention(self.name),
            self.steps,
            self.priority,
            self.resources,
            self.last_error,
        )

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

    def _stepped(self) -> None:
        """After a step: the status at once if it says more than the count, else when due."""
        if self._status_sink is None:
            return
        beyond = (self.state, self.scheduler.has_attention(self.name), self.last_error)
        if beyond != self._status_sent:
            self.publish_status()
        elif self._status_timer is None:  # else the timer already sends the latest
            wait = self._status_due - time.monotonic()
            if wait <= 0:
                self.publish_status()
            else:
                loop = asyncio.get_running_loop()
                self._status_timer = loop.call_later(wait, self.publish_status)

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
                self.state = "working"
                try:
                    result = await self.handle(request)
                except asyncio.CancelledError:
                    fut.cancel()
                    raise
                except Exception as exc:
                    self.state = "failed"
                    self.last_error = f"{type(exc).__name__}: {exc}"
                    self.publish_status()
                    if not fut.done():
                        fut.set_exception(exc)
                    raise
                self.steps += 1
                self.state = "idle"
                if not fut.done():
                    fut.set_result(result)
                self._stepped()
        finally:
            if self._status_timer is not None:  # the last count, not left to a timer
                self.publish_status()

    @abstractmethod
    async def handle(self, request: Req) -> Res:
        """One step of this agent's prerogative."""
