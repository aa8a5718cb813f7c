"""Compiled kernels for the Conditioning agent's hot path (numba), and the switch that picks them.

Each planning iteration scores a dozen hypothetical hand frames, each with every finger's
inverse kinematics, link clearance and weighted capacities. In numpy that is a few hundred calls
on arrays of some fifty rows, and numpy's per-call cost, not the arithmetic, sets the time. The
kernels (:mod:`mansoc.domain._compiled`, called through :mod:`mansoc.domain._bindings`) do the
same computations row by row in compiled loops: the fingers' reach (``reach.reach_group``), the
compliance score (``compliance.hand_compliance_errors``), the Object Prerogative's error, its
gradient and its line search from the sites alone (``conditioning``), the closest points of the
wrench set (``wrench_set.closest_points``), the arm's reach margins (``Puma560.reach_margins``)
and the Displacement Prerogative's control step (``displacement.follow_contacts``).

**One switch.** Each of those functions is its numpy definition, decorated with its fast path:
``@kernels.fast_path(compiled)``. :func:`fast_path` is the only place that asks whether the
kernels are in use (:func:`enabled`); a fast path returns :data:`DECLINED` where its kernel does
not apply (a shape the kernels do not know, a span whose basis is not well set), and the
definition answers. Shapes describe themselves (``Surface.kernel_shape``); the kernels' codes for
them, and the argument structures, are :mod:`mansoc.domain.kernel_args`.

The numpy functions stay the definition: every kernel is tested equal to its numpy counterpart
to round-off. The one intended difference: the weighted index is ``W³ √det(J Jᵀ)`` in the
kernels where numpy takes the product of the singular values (equal in exact arithmetic; at an
exact singularity the determinant may round to ≤ 0, and the posture then counts as unreachable,
where it would count as reaching with an index of ~1e-20).

numba compiles on first use and caches the machine code on disk beside this package
(``python -m mansoc.domain.kernels`` does it ahead of time; ``make`` runs it at install). Its
import costs ~0.2 s, so the kernels are loaded only by the processes that plan, on their first
call. ``MANSOC_KERNELS=numpy`` (or numba missing) selects the numpy path everywhere; a run
records which path it took.
"""

from __future__ import annotations

import enum
import functools
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import ModuleType
from typing import ParamSpec, TypeVar

__all__ = ["DECLINED", "Declined", "backend", "enabled", "fast_path", "ready", "using"]

P = ParamSpec("P")
R = TypeVar("R")

_ENV = "MANSOC_KERNELS"
_choice: bool | None = None  # None: decide from the environment on first use
_ready = False  # the kernels have been loaded (ready())


def _bindings() -> ModuleType:
    # Imported on first use: the bindings import this module (for DECLINED).
    from mansoc.domain import _bindings

    return _bindings


def _wanted() -> bool:
    """Whether the environment allows the kernels (``MANSOC_KERNELS`` is not ``numpy``)."""
    return os.environ.get(_ENV, "compiled").strip().lower() != "numpy"


def enabled() -> bool:
    """Whether the compiled kernels are in use (numba importable, not switched off)."""
    global _choice
    if _choice is None:
        _choice = _wanted() and _bindings().load() is not None
    return _choice


def backend() -> str:
    """``"compiled"`` or ``"numpy"``: the path the hot loops take (for logs and summaries)."""
    return "compiled" if enabled() else "numpy"


class Declined(enum.Enum):
    """A fast path's answer where its kernels do not apply (an object they do not know, a span
    whose basis is not well set): the numpy definition answers instead."""

    DECLINED = enum.auto()


DECLINED = Declined.DECLINED


def fast_path(
    compiled: Callable[P, R | Declined],
) -> Callable[[Callable[P, R]], Callable[P, R]]:
    """Give a numpy definition its compiled fast path: the one place that decides which runs.

    The decorated function calls ``compiled`` when the kernels are in use and its definition
    otherwise, or when ``compiled`` returns :data:`DECLINED`. The definition stays reachable as
    ``.definition`` (tests hold the two equal).
    """

    def decorate(definition: Callable[P, R]) -> Callable[P, R]:
        @functools.wraps(definition)
        def chosen(*args: P.args, **kwargs: P.kwargs) -> R:
            if enabled():
                out = compiled(*args, **kwargs)
                if not isinstance(out, Declined):
                    return out
            return definition(*args, **kwargs)

        chosen.definition = definition  # type: ignore[attr-defined]
        return chosen

    return decorate


@contextmanager
def using(compiled: bool) -> Iterator[None]:
    """Force the compiled (if available) or the numpy path inside the block (tests, benchmarks).

    ``MANSOC_KERNELS=numpy`` makes them unavailable: a process so started never loads them."""
    global _choice
    before = _choice
    _choice = compiled and _wanted() and _bindings().load() is not None
    try:
        yield
    finally:
        _choice = before


def ready() -> None:
    """Load the kernels now (import, disk cache, first dispatch) if they are in use, so that
    the first planning step does not pay for it (~0.4 s); once per process."""
    global _ready
    if not _ready and enabled():
        _bindings().warm()
    _ready = True


if __name__ == "__main__":
    if _bindings().load() is None:
        print("numba is unavailable: the numpy path will be used")
    else:
        print(f"compiled kernels ready in {_bindings().warm():.1f} s")
