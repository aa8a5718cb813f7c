"""The Equilibrium Prerogative's mathematics: contact forces that hold a load (docs/scenarios.md).

Given the contact wrench columns ``W`` (``6 × m·k``, unit normal force per column, torques
scaled by ρ) and an external wrench ``w_ext`` on the object, find intensities ``c ≥ 0`` with
``W c = −w_ext`` and at least ``min_normal`` newtons of normal force at every contact, minimising
the largest intensity ``max_j c_j`` — the most evenly shared grip. This is a linear program,
solved with ``scipy.optimize.linprog`` (HiGHS). Positive combinations of the friction-pyramid
columns stay inside each friction cone by construction. No solution means the contacts are not
in force closure for that load, and the result says so.

The control loop solves the same program over and over while only the load turns (gravity in
the object frame, as the object rotates): :class:`GripSolver` keeps one HiGHS instance per
contact set and changes only the equality rows' right-hand side, so each solve is a dual simplex
warm-started from the last optimal basis — a few pivots instead of a fresh solve through
``linprog`` (~1.7 ms, mostly set-up). Both paths solve the same program with the same solver;
the optimal value is the same, and where the optimum is not unique the intensities may be a
different optimal vertex. :func:`equilibrium_forces` is the one-shot ``linprog`` path.

Joint torques follow as ``τ = Jᵀ f`` with ``f`` the force the finger applies, in its base frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import highspy
import numpy as np
from highspy._core import _Highs
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog
from scipy.sparse import csc_array

from mansoc.domain.contact import wrench_matrix
from mansoc.domain.geometry import as_vector

__all__ = [
    "EquilibriumResult",
    "GripProgram",
    "GripSolver",
    "cone_ratio",
    "cone_violation",
    "cone_violations",
    "equilibrium_forces",
    "joint_torques",
    "scaled_wrench",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class EquilibriumResult:
    """Intensities per contact column, the contact forces, and whether a solution exists."""

    feasible: bool
    message: str
    intensities: FloatArray  # (k, m)
    forces: FloatArray  # (k, 3), object frame, newtons
    normal_forces: FloatArray  # (k,)
    max_intensity: float


def scaled_wrench(force: ArrayLike, torque: ArrayLike, torque_scale: float) -> FloatArray:
    """An external wrench in the contact wrench convention: ``[f ; τ / ρ]``."""
    return np.concatenate([as_vector(force), as_vector(torque) / torque_scale])


@dataclass(frozen=True, eq=False)
class GripProgram:
    """The grip LP of one contact set: ``min t`` over ``x = [c ; t] ≥ 0`` subject to
    ``A_eq x = −w_ext`` (the load is the only thing that varies) and ``A_ub x ≤ b_ub``."""

    cost: FloatArray  # (n,)
    a_eq: FloatArray  # (6, n)
    a_ub: FloatArray  # (k·m + k, n)
    b_ub: FloatArray  # (k·m + k,)
    forces: FloatArray  # (k, m, 3), each column's force
    normals: FloatArray  # (k, 3)

    @classmethod
    def build(
        cls, wrenches: ArrayLike, forces: ArrayLike, normals: ArrayLike, min_normal: float = 0.0
    ) -> GripProgram:
        """``wrenches`` ``(k, 6, m)``; ``forces`` ``(k, m, 3)``, the columns' forces;
        ``normals`` ``(k, 3)``, inward unit normals."""
        w = np.asarray(wrenches, dtype=float)
        f = np.asarray(forces, dtype=float)
        n = np.asarray(normals, dtype=float)
        k, _, m = w.shape
        nvar = k * m + 1  # intensities, then the bound t on each of them
        cost = np.zeros(nvar)
        cost[-1] = 1.0
        a_eq = np.zeros((6, nvar))
        a_eq[:, :-1] = wrench_matrix(w)
        # c_j − t ≤ 0 for every column; −(normal force of contact i) ≤ −min_normal.
        a_ub = np.zeros((k * m + k, nvar))
        a_ub[: k * m, : k * m] = np.eye(k * m)
        a_ub[: k * m, -1] = -1.0
        normal_parts = np.einsum("kmi,ki->km", f, n)  # each column's normal component
        for i in range(k):
            a_ub[k * m + i, i * m : (i + 1) * m] = -normal_parts[i]
        b_ub = np.concatenate([np.zeros(k * m), np.full(k, -min_normal)])
        return cls(cost, a_eq, a_ub, b_ub, f, n)

    def result(self, x: FloatArray | None) -> EquilibriumResult:
        """The equilibrium of an optimal ``x`` (``None``: no solution)."""
        k, m, _ = self.forces.shape
        if x is None:
            return EquilibriumResult(
                False,
                "not in force closure for this load",
                np.zeros((k, m)),
                np.zeros((k, 3)),
                np.zeros(k),
                float("inf"),
            )
        c = np.maximum(x[:-1].reshape(k, m), 0.0)
        contact_forces = np.einsum("km,kmi->ki", c, self.forces)
        return EquilibriumResult(
            True,
            "in equilibrium",
            c,
            contact_forces,
            np.einsum("ki,ki->k", contact_forces, self.normals),
            float(x[-1]),
        )


def equilibrium_forces(
    wrenches: ArrayLike,
    forces: ArrayLike,
    normals: ArrayLike,
    external: ArrayLike,
    *,
    min_normal: float = 0.0,
) -> EquilibriumResult:
    """Solve the grip LP once (``linprog``; see :class:`GripProgram` for the arguments and
    ``external``, the 6-D scaled external wrench)."""
    lp = GripProgram.build(wrenches, forces, normals, min_normal)
    res = linprog(
        lp.cost,
        A_ub=lp.a_ub,
        b_ub=lp.b_ub,
        A_eq=lp.a_eq,
        b_eq=-as_vector(external, 6),
        bounds=[(0, None)] * lp.cost.size,
        method="highs",
    )
    return lp.result(None if res.status != 0 or res.x is None else np.asarray(res.x))


class GripSolver:
    """The grip LP of one contact set, re-solved for each new load from the last basis.

    The one piece of state in the domain: a cache of the solver's basis, so the value of
    :meth:`solve` is the LP optimum whatever was solved before — and of the last load's answer:
    a hold asks for the same load at every step of its 1 kHz loop, and is given it again.
    """

    def __init__(self, program: GripProgram) -> None:
        self.program = program
        a = np.vstack([program.a_eq, program.a_ub])
        matrix = csc_array(a)
        inf = highspy.kHighsInf
        lp = highspy.HighsLp()
        lp.num_col_ = program.cost.size
        lp.num_row_ = a.shape[0]
        lp.col_cost_ = program.cost
        lp.col_lower_ = np.zeros(program.cost.size)
        lp.col_upper_ = np.full(program.cost.size, inf)
        lp.row_lower_ = np.concatenate([np.zeros(6), np.full(program.b_ub.size, -inf)])
        lp.row_upper_ = np.concatenate([np.zeros(6), program.b_ub])
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.num_col_ = program.cost.size
        lp.a_matrix_.num_row_ = a.shape[0]
        lp.a_matrix_.start_ = matrix.indptr
        lp.a_matrix_.index_ = matrix.indices
        lp.a_matrix_.value_ = matrix.data
        # The bare binding: highspy.Highs adds a callback layer that prints a banner on creation.
        self._highs = _Highs()
        self._highs.setOptionValue("output_flag", False)
        self._highs.passModel(lp)
        self._last: tuple[bytes, EquilibriumResult] | None = None

    def solve(self, external: ArrayLike) -> EquilibriumResult:
        """The grip holding the scaled external wrench ``external`` (6,)."""
        b = -as_vector(external, 6)
        key = b.tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        result = self._solve(b)
        self._last = (key, result)
        return result

    def _solve(self, b: FloatArray) -> EquilibriumResult:
        h = self._highs
        for row, value in enumerate(b.tolist()):
            h.changeRowBounds(row, value, value)
        h.run()
        if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            # Infeasible from a warm start: confirm from scratch before saying so.
            h.clearSolver()
            h.run()
        if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            h.clearSolver()  # the next load starts afresh
            return self.program.result(None)
        return self.program.result(np.asarray(h.getSolution().col_value, dtype=float))


def cone_violation(force: ArrayLike, normal: ArrayLike, friction: float) -> float:
    """How far a contact force lies outside its friction cone (≤ 0 inside):
    ``|f_t| − μ f_n``, with ``f_n`` along the inward normal."""
    return float(cone_violations(as_vector(force)[None], as_vector(normal)[None], friction)[0])


def cone_violations(forces: ArrayLike, normals: ArrayLike, friction: float) -> FloatArray:
    """:func:`cone_violation` of ``k`` contacts at once: forces and normals ``(k, 3)``."""
    f = np.asarray(forces, dtype=float)
    n = np.asarray(normals, dtype=float)
    fn = np.einsum("ki,ki->k", f, n)
    ft = np.linalg.norm(f - fn[:, None] * n, axis=1)
    return np.asarray(ft - friction * fn, dtype=float)


def cone_ratio(force: Sequence[float], normal: Sequence[float], friction: float) -> float:
    """``|f_t| / (μ f_n)`` of one sensed contact force (3 numbers each, plain floats: read for
    every contact of every hand state, 500 Hz, where numpy's per-call cost would be most of the
    work): 1 on the cone's edge, above 1 outside it, ``inf`` for a force that does not push or
    a frictionless contact."""
    fx, fy, fz = map(float, force)
    nx, ny, nz = map(float, normal)
    fn = fx * nx + fy * ny + fz * nz
    bound = friction * fn
    if not bound > 1e-12:
        return math.inf
    tx, ty, tz = fx - fn * nx, fy - fn * ny, fz - fn * nz
    return math.sqrt(tx * tx + ty * ty + tz * tz) / bound


def joint_torques(jacobian: ArrayLike, force_in_finger_frame: ArrayLike) -> FloatArray:
    """``τ = Jᵀ f`` for the force the fingertip applies (finger base frame)."""
    return np.asarray(np.asarray(jacobian, dtype=float).T @ as_vector(force_in_finger_frame))
