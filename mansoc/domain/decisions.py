"""Choices among candidates that do not depend on round-off (docs/conventions.md, Decisions).

Every choice the planner makes — a virtual displacement, a line-search step, a stall, a regrasp
site, a partition — compares scores. Scores computed on another machine, BLAS build or kernel
path differ in their last bits, so a comparison decided by those bits would change the run. Here
two scores within ``REL`` relative (``ABS`` absolute) of each other are **tied**, an improvement
smaller than that is **no improvement**, and among tied candidates the first in the caller's
fixed order wins.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["ABS", "REL", "best_improving", "best_index", "compare", "improves", "tolerance"]

REL = 1e-9
"""Scores within this fraction of the larger magnitude are tied."""

ABS = 1e-15
"""… or within this absolute amount (scores near zero)."""


def tolerance(reference: float) -> float:
    """How much a score must beat ``reference`` by to count."""
    return max(REL * abs(reference), ABS)


def improves(new: float, old: float, *, maximize: bool = False) -> bool:
    """Whether ``new`` is better than ``old`` by more than the tolerance."""
    if maximize:
        return new > old + tolerance(old)
    return new < old - tolerance(old)


def compare(a: float, b: float, *, maximize: bool = False) -> int:
    """A sort comparator: −1 when ``a`` is better than ``b`` beyond the tolerance, 1 when
    worse, 0 when tied (a stable sort then keeps the given order)."""
    if improves(a, b, maximize=maximize):
        return -1
    if improves(b, a, maximize=maximize):
        return 1
    return 0


def best_index(scores: Sequence[float | None], *, maximize: bool = False) -> int | None:
    """The first candidate tied with the best score (``None`` entries are no candidates);
    None when there is none."""
    best: float | None = None
    for s in scores:
        if s is not None and (best is None or (s > best if maximize else s < best)):
            best = s
    if best is None:
        return None
    for k, s in enumerate(scores):
        if s is not None and not improves(best, s, maximize=maximize):
            return k
    return None  # pragma: no cover - the best is tied with itself


def best_improving(
    scores: Sequence[float | None], reference: float, *, maximize: bool = False
) -> int | None:
    """:func:`best_index` among the candidates that improve on ``reference``; None when none
    does."""
    better = [
        s if s is not None and improves(s, reference, maximize=maximize) else None for s in scores
    ]
    return best_index(better, maximize=maximize)
