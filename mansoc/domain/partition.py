"""Partitioning the contact set into cooperating subsets (the paper's §3).

A subset can hold the object alone when it passes the robustness test — its task error (the
task's Ω_R and Ω_T) is within tolerance — and the Equilibrium Prerogative finds grip forces for
the current external load with at least the minimum grip at each of its contacts. While such a
subset holds, the complementary contacts are free to lift, migrate and be placed again.

A subset can balance a load only just: three fingers along a helix on a cylinder hold its weight
for exactly one direction of it (a 2° turn of the weight and no grip forces exist), and on
compliant fingertips such a subset lets the object roll off. ``tilt_deg`` asks for a margin: the
subset must also hold the load turned that far each way about two axes perpendicular to it
(:func:`tilted_loads`) — a load known to within that angle, the support's margin.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from mansoc.domain.equilibrium import EquilibriumResult
from mansoc.domain.grasp import ContactSystem
from mansoc.domain.task import Task

__all__ = [
    "Hold",
    "holding_subsets",
    "replaceable",
    "subset_holds",
    "tilted_loads",
]

FloatArray = NDArray[np.float64]


def tilted_loads(external: ArrayLike, tilt_deg: float) -> list[FloatArray]:
    """The load with its force and torque turned ``tilt_deg`` each way about two axes
    perpendicular to its force: first about ``z × f`` (the object's axis, unless the force is
    along it, then ``x × f``), then about ``f ×`` that; none without a tilt or a force."""
    w = np.asarray(external, dtype=float)
    size = float(np.linalg.norm(w[:3]))
    if tilt_deg <= 0 or size == 0:
        return []
    d = w[:3] / size
    first = np.cross([0.0, 0.0, 1.0], d)
    if float(np.linalg.norm(first)) < 1e-6:  # the force along the axis: another reference
        first = np.cross([1.0, 0.0, 0.0], d)
    first /= np.linalg.norm(first)
    out = []
    for axis in (first, np.cross(d, first)):
        for sign in (1.0, -1.0):
            r = Rotation.from_rotvec(sign * np.radians(tilt_deg) * axis).as_matrix()
            out.append(np.concatenate([r @ w[:3], r @ w[3:]]))
    return out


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
    tilt_deg: float = 0.0,
) -> Hold | None:
    """The subset's :class:`Hold` if it passes the robustness test and holds the load (every
    force ``cone_margin`` of μ inside its cone), and the load tilted ``tilt_deg`` too (the
    equilibrium is the load's own)."""
    idx = list(subset)
    sub = cs.subset(idx)
    error = sub.evaluate(task).error
    if error > tolerance:
        return None
    eq = sub.equilibrium(external, min_normal=min_normal, cone_margin=cone_margin)
    if not eq.feasible:
        return None
    for load in tilted_loads(external, tilt_deg):
        if not sub.equilibrium(load, min_normal=min_normal, cone_margin=cone_margin).feasible:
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
    tilt_deg: float = 0.0,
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
                tilt_deg=tilt_deg,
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
    tilt_deg: float = 0.0,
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
            tilt_deg=tilt_deg,
        )
    ]
