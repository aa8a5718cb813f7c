"""Partitioning the contact set into cooperating subsets (the paper's §3).

A subset can hold the object alone when it passes the robustness test — its task error (the
task's Ω_R and Ω_T) is within tolerance — and the Equilibrium Prerogative finds grip forces for
the current external load with at least the minimum grip at each of its contacts. While such a
subset holds, the complementary contacts are free to lift, migrate and be placed again.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mansoc.domain.equilibrium import EquilibriumResult
from mansoc.domain.grasp import ContactSystem
from mansoc.domain.task import Task

__all__ = [
    "Hold",
    "holding_subsets",
    "replaceable",
    "subset_holds",
]


@dataclass(frozen=True, eq=False)
class Hold:
    """A subset of contact indices, its task error and its equilibrium."""

    contacts: tuple[int, ...]
    error: float
    equilibrium: EquilibriumResult

    @property
    def holds(self) -> bool:
        return self.equilibrium.feasible


def subset_holds(
    cs: ContactSystem,
    subset: Sequence[int],
    task: Task,
    external: ArrayLike,
    *,
    min_normal: float,
    tolerance: float,
    cone_margin: float = 0.0,
) -> Hold | None:
    """The subset's :class:`Hold` if it passes the robustness test and holds the load (every
    force ``cone_margin`` of μ inside its cone)."""
    idx = list(subset)
    sub = cs.moved(cs.u[idx], cs.v[idx])
    error = sub.evaluate(task).error
    if error > tolerance:
        return None
    eq = sub.equilibrium(external, min_normal=min_normal, cone_margin=cone_margin)
    if not eq.feasible:
        return None
    return Hold(tuple(idx), error, eq)


def holding_subsets(
    cs: ContactSystem,
    task: Task,
    external: ArrayLike,
    *,
    min_normal: float,
    tolerance: float,
    without: Sequence[int] | None = None,
    sizes: Sequence[int] | None = None,
    cone_margin: float = 0.0,
) -> list[Hold]:
    """Every proper subset (largest first) that can hold the object alone.

    ``without``: only subsets that leave out all of these contacts (the ones to be lifted);
    ``sizes``: only subsets of these sizes.
    """
    k = len(cs)
    out: list[Hold] = []
    excluded = set(without or ())
    for size in sizes or range(k - 1, 0, -1):
        for subset in itertools.combinations(range(k), size):
            if excluded & set(subset):
                continue
            hold = subset_holds(
                cs,
                subset,
                task,
                np.asarray(external, dtype=float),
                min_normal=min_normal,
                tolerance=tolerance,
                cone_margin=cone_margin,
            )
            if hold is not None:
                out.append(hold)
    return out


def replaceable(
    cs: ContactSystem,
    task: Task,
    external: ArrayLike,
    *,
    min_normal: float,
    tolerance: float,
    among: Sequence[int] | None = None,
    cone_margin: float = 0.0,
) -> list[int]:
    """The contacts (of ``among``; all by default) that could each be lifted in turn: for each,
    some subset of all the others holds the object alone."""
    return [
        j
        for j in (range(len(cs)) if among is None else among)
        if holding_subsets(
            cs,
            task,
            external,
            min_normal=min_normal,
            tolerance=tolerance,
            without=[j],
            sizes=(len(cs) - 1,),
            cone_margin=cone_margin,
        )
    ]
