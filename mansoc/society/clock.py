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

A machine that runs other busy threads beside the loop — a real-time simulation of the hand
on two cores — preempts it for milliseconds at a time, and no cut in the step's cost keeps it
on its ticks then. As a robot's controller does, the loop can then run at real-time priority
(``actuation.realtime_priority``): :meth:`ControlClock.paced` puts the event loop's thread under
``SCHED_FIFO`` at that priority while it paces, and the process's other threads one below it —
zenoh's, which bring the hand's state and the replies, and hold the GIL while they hand them
over: one preempted there would stall the loop as surely as the loop preempted. When the loop
stops pacing (done, or preempted for a regrasp) every thread is put back as it was, and one
started meanwhile at the ordinary priority. It needs the permission to (Linux, and root,
``CAP_SYS_NICE`` or an ``RLIMIT_RTPRIO``); refused, the loop paces at the ordinary priority
and says so. The proxies are other processes and keep theirs.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import threading
import time
from collections.abc import Awaitable, Callable, Iterator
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
    realtime_priority: int | None = None  # SCHED_FIFO priority while pacing (None: ordinary)
    refused: str | None = None  # why the real-time priority was refused, once it was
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

    @contextlib.contextmanager
    def paced(self, say: Callable[[str], None] | None = None) -> Iterator[None]:
        """While the loop paces: its thread at :attr:`realtime_priority` and the process's
        other threads one below (module doc), if asked for and permitted (else
        :attr:`refused` says why, and ``say`` is told, the first time: it is not asked
        again); after it, every thread as it was, and one started meanwhile at the ordinary
        priority."""
        if self.realtime_priority is None or self.refused is not None:
            yield
            return
        try:
            before = _policies()
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.realtime_priority))
        except (OSError, AttributeError) as exc:  # not permitted (or not Linux): as it is
            why = exc.strerror if isinstance(exc, OSError) else "not on this platform"
            self.refused = f"{why} (needs Linux and root, CAP_SYS_NICE or an RLIMIT_RTPRIO)"
            if say is not None:
                say(f"real-time priority refused: {self.refused}; paced at the ordinary priority")
            yield
            return
        me = threading.get_native_id()
        below = os.sched_param(max(1, self.realtime_priority - 1))
        for tid in before:
            if tid != me:
                with contextlib.suppress(OSError):  # ended meanwhile
                    os.sched_setscheduler(tid, os.SCHED_FIFO, below)
        try:
            yield
        finally:
            ordinary = (os.SCHED_OTHER, os.sched_param(0))
            for tid in _tasks():
                policy, param = before.get(tid, ordinary)
                with contextlib.suppress(OSError):
                    os.sched_setscheduler(tid, policy, param)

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
            "realtime_priority": None if self.refused is not None else self.realtime_priority,
        }


def _tasks() -> list[int]:
    """The process's threads (their ids, as the scheduler knows them)."""
    return [int(tid) for tid in os.listdir("/proc/self/task")]


def _policies() -> dict[int, tuple[int, os.sched_param]]:
    """Each thread's scheduling policy and parameters (a thread that ends meanwhile is left
    out)."""
    out = {}
    for tid in _tasks():
        with contextlib.suppress(ProcessLookupError):
            out[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid))
    return out
