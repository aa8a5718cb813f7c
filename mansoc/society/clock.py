"""The control loop's clock: a step on every tick of a fixed rate.

Without a rate the Actuation loop starts each step as soon as the one before it is done, and so
runs as fast as the machine lets it. With one (``actuation.rate_hz``) it is a control loop in
the ordinary sense: step k starts on its tick ``t0 + k / rate``, and the loop sleeps, leaving
the processor to the hand's state stream and to the other processes on the machine, until the
tick comes. The ticks are absolute: a step that starts late is followed at once by the next if
its tick has passed, so the loop keeps its mean rate as long as a step takes less than a period
on average. A step late by more than :data:`RESTART_PERIODS` periods (a stall: a regrasp's
planning, a swapped-out process) restarts the clock at that step instead of catching up in a
burst.

The event loop's sleeps are as fine as its selector's timeout (epoll's: a millisecond, rounded
up), so at 1 kHz a step can start up to about a period after its tick; a step that starts more
than a whole period after its tick is counted ``late``. What the clock kept is in the summary's
``actuation.clock``, with the event loop thread's CPU time per period (``loop_cpu_ms``: all
the thread ran from one step's start to the next, the step and every callback between, from
``time.thread_time``, which a wait for a core does not count): whether this machine can give
the loop its rate at all. A period the loop was away for (:meth:`ControlClock.restart`) is
not counted.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

__all__ = ["RESTART_PERIODS", "ControlClock"]

RESTART_PERIODS = 5  # a step this many periods late restarts the clock (no catch-up burst)


@dataclass
class ControlClock:
    """Ticks at ``rate_hz``; :meth:`tick` waits for the next one (see the module doc)."""

    rate_hz: float
    clock: Callable[[], float] = time.monotonic
    sleep: Callable[[float], Awaitable[Any]] = asyncio.sleep
    cpu: Callable[[], float] = time.thread_time  # the loop thread's CPU time
    steps: int = 0
    late: int = 0  # steps started more than a period after their tick
    restarts: int = 0  # stalls after which the clock started again (a first start is none)
    max_late_s: float = 0.0
    cpu_s: float = 0.0  # the loop thread's CPU time over the periods counted
    cpu_periods: int = 0
    _next: float | None = field(default=None, repr=False)
    _cpu_at: float | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"a control clock's rate must be positive, got {self.rate_hz}")

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    def restart(self) -> None:
        """The next step starts the clock again (the loop was away: a regrasp, a preemption)."""
        self._next = None
        self._cpu_at = None

    async def tick(self) -> None:
        """Until this step's tick (at once if it has passed)."""
        period = self.period
        now = self.clock()
        if self._next is None:
            self._next = now
        wait = self._next - now
        if wait > 0:
            await self.sleep(wait)
            now = self.clock()
        behind = now - self._next
        cpu = self.cpu()
        if self._cpu_at is not None:
            self.cpu_s += cpu - self._cpu_at
            self.cpu_periods += 1
        self._cpu_at = cpu
        self.steps += 1
        if behind > period:
            self.late += 1
        self.max_late_s = max(self.max_late_s, behind)
        if behind > RESTART_PERIODS * period:
            self.restarts += 1
            self._next = now
        self._next += period

    def summary(self) -> dict[str, Any]:
        """The summary's ``actuation.clock``."""
        return {
            "rate_hz": self.rate_hz,
            "steps": self.steps,
            "late_steps": self.late,
            "restarts": self.restarts,
            "max_late_ms": 1e3 * self.max_late_s,
            "loop_cpu_ms": 1e3 * self.cpu_s / self.cpu_periods if self.cpu_periods else None,
        }
