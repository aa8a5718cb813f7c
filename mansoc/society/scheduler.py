"""The top level of the paper's Figure 1: attention, interrupts and the supervisor.

The :class:`Scheduler` holds the attention: at most one top-level agent has it at a time. An
agent waits for it with ``await scheduler.attention(name)``; the scheduler grants it with
``grant(name, cause)``; a higher-priority condition calls ``interrupt(cause, to=...)``, which
revokes the holder's attention at once — the holder notices at its next
``await scheduler.checkpoint(name)`` and gets :class:`Preempted` — and grants it to ``to``.
Every switch is recorded as an :class:`AttentionSwitch` with its cause and its latency: the
time from the grant or interrupt to the moment the new holder actually starts. A switch whose
holder never starts because the run ended first (a halt racing the end of the society) is
recorded by ``settle()`` with the latency until then.

:func:`supervise` runs agent coroutines as tasks; the first exception ends the run with
status ``failed`` and the traceback, every other task is cancelled and awaited, so nothing is
left hanging.
"""

from __future__ import annotations

import asyncio
import time
import traceback
from collections.abc import Callable, Coroutine, Iterable
from dataclasses import dataclass, field
from typing import Any

from mansoc.errors import MansocError
from mansoc.society.messages import AttentionSwitch

__all__ = [
    "AttentionSwitch",
    "Preempted",
    "Scheduler",
    "SupervisorResult",
    "supervise",
]


class Preempted(MansocError):
    """Raised at a checkpoint in an agent whose attention was revoked."""


@dataclass
class _Pending:
    from_agent: str | None
    to_agent: str | None
    cause: str
    t_request: float


@dataclass
class Scheduler:
    """Holds the attention and records every switch."""

    on_switch: Callable[[AttentionSwitch], None] | None = None
    clock: Callable[[], float] = time.perf_counter
    holder: str | None = None
    switches: list[AttentionSwitch] = field(default_factory=list)
    pace: float = 0.0  # s: the least time from one step to the next (0: as fast as it goes)
    _t0: float = field(default=0.0, init=False)
    _next_step: float = field(default=0.0, init=False)
    _pending: _Pending | None = field(default=None, init=False)
    _changed: asyncio.Event | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        self._t0 = self.clock()

    def _event(self) -> asyncio.Event:
        if self._changed is None:
            self._changed = asyncio.Event()
        return self._changed

    def _set_holder(self, to: str | None, cause: str) -> None:
        self._pending = _Pending(self.holder, to, cause, self.clock())
        self.holder = to
        event = self._event()
        event.set()
        self._changed = asyncio.Event()
        if to is None:
            self._record()

    def _record(self) -> None:
        p = self._pending
        if p is None:
            return
        now = self.clock()
        switch = AttentionSwitch(
            t=p.t_request - self._t0,
            from_agent=p.from_agent,
            to_agent=p.to_agent,
            cause=p.cause,
            latency_s=now - p.t_request,
        )
        self._pending = None
        self.switches.append(switch)
        if self.on_switch is not None:
            self.on_switch(switch)

    def settle(self) -> None:
        """The run is over: record a switch whose new holder never started (latency until now)."""
        self._record()

    def grant(self, to: str | None, cause: str) -> None:
        """Give the attention to ``to`` (``None``: to nobody)."""
        if to == self.holder:
            return
        self._set_holder(to, cause)

    def interrupt(self, cause: str, to: str | None) -> None:
        """A higher-priority condition: revoke the holder's attention and give it to ``to``."""
        self._set_holder(to, cause)

    async def attention(self, name: str) -> None:
        """Wait until ``name`` holds the attention; the switch is recorded when it starts."""
        while self.holder != name:
            await self._event().wait()
        if self._pending is not None and self._pending.to_agent == name:
            self._record()

    async def checkpoint(self, name: str) -> None:
        """A preemption point: yield to the loop, then raise Preempted if attention was lost."""
        await asyncio.sleep(0)
        if self.holder != name:
            raise Preempted(f"{name} lost the attention")

    async def step(self, name: str) -> None:
        """The preemption point at the start of an iteration or a control step; with ``pace``
        the step starts no sooner than ``pace`` seconds after the one before, so a viewer can
        follow every state (the states themselves do not change)."""
        if self.pace <= 0:
            await self.checkpoint(name)
            return
        now = self.clock()
        wait = self._next_step - now
        self._next_step = max(now, self._next_step) + self.pace
        await asyncio.sleep(max(0.0, wait))
        if self.holder != name:
            raise Preempted(f"{name} lost the attention")

    def has_attention(self, name: str) -> bool:
        return self.holder == name


@dataclass(frozen=True)
class SupervisorResult:
    """How the supervised tasks ended: ``ok``, or ``failed`` with the agent and traceback."""

    status: str
    agent: str | None = None
    error: str | None = None
    traceback: str | None = None
    exception: BaseException | None = None


async def supervise(
    main: tuple[str, Coroutine[Any, Any, Any]],
    helpers: Iterable[tuple[str, Coroutine[Any, Any, Any]]] = (),
) -> SupervisorResult:
    """Run ``main`` and the ``helpers`` as tasks until ``main`` ends or any task fails.

    Helpers are expected to run until cancelled. On the first exception (or on ``main``
    finishing) every other task is cancelled and awaited.
    """
    tasks: dict[asyncio.Task[Any], str] = {}
    main_task = asyncio.create_task(main[1], name=main[0])
    tasks[main_task] = main[0]
    for name, coro in helpers:
        tasks[asyncio.create_task(coro, name=name)] = name
    result = SupervisorResult("ok")
    try:
        pending: set[asyncio.Task[Any]] = set(tasks)
        while pending:
            done, pending = await asyncio.wait(pending, return_when=asyncio.FIRST_COMPLETED)
            failed = [t for t in done if not t.cancelled() and t.exception() is not None]
            if failed:
                t = failed[0]
                exc = t.exception()
                assert exc is not None
                tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
                result = SupervisorResult(
                    "failed", tasks[t], f"{type(exc).__name__}: {exc}", tb, exc
                )
                break
            if main_task in done:
                break
    finally:
        for t in tasks:
            if not t.done():
                t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return result
