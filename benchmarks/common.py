"""What every benchmark returns: one measured figure, its baseline, and the target it answers."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Figure", "ms", "p99", "spread", "timed"]


@dataclass(frozen=True)
class Figure:
    """One row of RESULTS.md: a median (with spread), what it is compared with, and the target."""

    group: str
    measure: str
    value: str
    baseline: str = "-"
    ratio: str = "-"
    target: str = "-"
    met: bool | None = None  # None: no target

    @property
    def verdict(self) -> str:
        return "-" if self.met is None else ("met" if self.met else "NOT met")


def timed(fn: Callable[[], object], repeats: int) -> list[float]:
    """Wall times (s) of ``repeats`` calls."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def spread(xs: list[float]) -> float:
    """Interquartile range (the spread quoted next to each median)."""
    if len(xs) < 4:
        return max(xs) - min(xs)
    q = statistics.quantiles(xs, n=4)
    return q[2] - q[0]


def p99(xs: list[float]) -> float:
    """The 99th percentile (a control loop's tail)."""
    return statistics.quantiles(xs, n=100)[98]


def ms(xs: list[float]) -> str:
    return f"{1e3 * statistics.median(xs):.3g} ms (IQR {1e3 * spread(xs):.2g})"
