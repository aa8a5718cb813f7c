"""The contacts' wrench set and the task's distance to it (DESIGN.md §3.3, the default error).

The wrench set ``C = Σ_j conv{0, w_j1, …, w_jm}`` holds every wrench the contacts can apply to
the object with at most unit normal force each, inside their friction pyramids (the L∞ grasp
wrench space). The task's **distance error** is ``Σ_T |T − Π_C(T)|²`` over the requirements
``T``: zero exactly when every requirement lies in ``C``. It depends on no basis, so it is the
same on every machine.

- :func:`closest_points` — each requirement's closest point and column weights ``λ*`` by
  Wolfe's nearest-point algorithm (:mod:`mansoc.domain.nearest`; compiled when the kernels are
  on, the same source interpreted otherwise);
- :func:`closest_points_qp` — the **definition**: the same problem as a plain QP,
  ``min |T − W λ|²`` over ``λ ≥ 0`` with each contact's ``Σ λ ≤ 1``, solved by HiGHS (highspy);
  the tests hold the fast path to it within 1e-10;
- :func:`distance_gradient` — the error's gradient in the contacts' ``(u, v)`` by the envelope
  theorem, ``∂/∂q |T − W λ*|² = −2 (T − W λ*) · (∂W/∂q) λ*``;
- :func:`task_scale` — the task scale ``k*``, the largest ``k`` with ``k T ∈ C`` for every
  requirement at once (one LP, HiGHS through scipy).
"""

from __future__ import annotations

from dataclasses import dataclass

import highspy
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog
from scipy.sparse import coo_array

from mansoc.domain import kernels
from mansoc.domain.nearest import closest_point

__all__ = [
    "Closest",
    "closest_points",
    "closest_points_qp",
    "distance_gradient",
    "task_scale",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Closest:
    """Each requirement's closest point of the wrench set: squared distances ``(R,)``, the
    points ``(R, 6)`` and their column weights ``λ*`` ``(R, k, m)``."""

    requirements: FloatArray
    distances2: FloatArray
    points: FloatArray
    weights: FloatArray

    @property
    def error(self) -> float:
        """The distance error ``Σ_T |T − Π_C(T)|²`` (summed in requirement order)."""
        total = 0.0
        for d in self.distances2:
            total += float(d)
        return total

    @property
    def residuals(self) -> FloatArray:
        """``T − Π_C(T)`` per requirement ``(R, 6)``."""
        return np.asarray(self.requirements - self.points, dtype=float)


def _columns(wrenches: ArrayLike) -> tuple[FloatArray, int, int]:
    w = np.asarray(wrenches, dtype=float)
    if w.ndim != 3 or w.shape[1] != 6:
        raise ValueError(f"contact wrenches must be (k, 6, m), not {w.shape}")
    k, _, m = w.shape
    return np.ascontiguousarray(np.moveaxis(w, 1, 0).reshape(6, k * m)), k, m


def closest_points(wrenches: ArrayLike, requirements: ArrayLike) -> Closest:
    """Each requirement's closest point of the wrench set of contact wrenches ``(k, 6, m)``."""
    reqs = np.asarray(requirements, dtype=float).reshape(-1, 6)
    w_mat, k, m = _columns(wrenches)
    if kernels.enabled():
        d2, points, weights = kernels.closest_points(w_mat, k, m, reqs)
    else:
        d2 = np.zeros(reqs.shape[0])
        points = np.zeros((reqs.shape[0], 6))
        weights = np.zeros((reqs.shape[0], k * m))
        for t in range(reqs.shape[0]):
            d2[t] = closest_point(w_mat, k, m, reqs[t], weights[t], points[t])
    return Closest(reqs, d2, points, weights.reshape(-1, k, m))


def closest_points_qp(wrenches: ArrayLike, requirements: ArrayLike) -> Closest:
    """:func:`closest_points` by its definition: ``min |x|²`` over ``x = T − W λ``, ``λ ≥ 0``,
    each contact's ``Σ λ ≤ 1``, one HiGHS QP per requirement."""
    reqs = np.asarray(requirements, dtype=float).reshape(-1, 6)
    w_mat, k, m = _columns(wrenches)
    n = k * m
    d2 = np.zeros(reqs.shape[0])
    points = np.zeros((reqs.shape[0], 6))
    weights = np.zeros((reqs.shape[0], n))
    # Columns: x (6, free), λ (n, ≥ 0). Rows: x + W λ = T (6), Σ_c λ_jc ≤ 1 (k).
    a = np.zeros((6 + k, 6 + n))
    a[:6, :6] = np.eye(6)
    a[:6, 6:] = w_mat
    for j in range(k):
        a[6 + j, 6 + j * m : 6 + (j + 1) * m] = 1.0
    csc = coo_array(a).tocsc()
    for t, target in enumerate(reqs):
        lp = highspy.HighsLp()
        lp.num_col_ = 6 + n
        lp.num_row_ = 6 + k
        lp.col_cost_ = np.zeros(6 + n)
        lp.col_lower_ = np.concatenate([np.full(6, -highspy.kHighsInf), np.zeros(n)])
        lp.col_upper_ = np.full(6 + n, highspy.kHighsInf)
        lp.row_lower_ = np.concatenate([target, np.full(k, -highspy.kHighsInf)])
        lp.row_upper_ = np.concatenate([target, np.ones(k)])
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = csc.indptr.astype(np.int32)
        lp.a_matrix_.index_ = csc.indices.astype(np.int32)
        lp.a_matrix_.value_ = csc.data
        hess = highspy.HighsHessian()
        hess.dim_ = 6 + n
        hess.format_ = highspy.HessianFormat.kTriangular
        hess.start_ = np.concatenate([np.arange(7), np.full(n, 6)]).astype(np.int32)
        hess.index_ = np.arange(6, dtype=np.int32)
        hess.value_ = np.full(6, 2.0)
        model = highspy.HighsModel()
        model.lp_ = lp
        model.hessian_ = hess
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.passModel(model)
        h.run()
        if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            raise RuntimeError(f"the distance QP did not solve: {h.modelStatusToString(h.getModelStatus())}")
        z = np.asarray(h.getSolution().col_value, dtype=float)
        x = z[:6]
        weights[t] = np.maximum(z[6:], 0.0)
        points[t] = target - x
        d2[t] = float(x @ x)
    return Closest(reqs, d2, points, weights.reshape(-1, k, m))


def distance_gradient(
    closest: Closest, du: ArrayLike, dv: ArrayLike, free: ArrayLike
) -> FloatArray:
    """The distance error's gradient ``(k, 2)`` in the free contacts' ``(u, v)``, from the
    closest points' weights and the derivative wrenches ``∂w/∂u``, ``∂w/∂v`` ``(k, 6, m)``
    (envelope theorem: the weights stay optimal to first order)."""
    free_mask = np.asarray(free, dtype=bool)
    res = closest.residuals  # (R, 6)
    lam = closest.weights  # (R, k, m)
    out = np.zeros((lam.shape[1], 2))
    for q, dw in enumerate((np.asarray(du, dtype=float), np.asarray(dv, dtype=float))):
        # −2 Σ_T Σ_c λ_Tjc r_T · ∂w_jc
        moved = np.einsum("tjc,jic->tji", lam, dw)  # (R, k, 6): (∂W_j) λ_Tj
        out[:, q] = -2.0 * np.einsum("ti,tji->j", res, moved)
    out[~free_mask] = 0.0
    return out


def task_scale(wrenches: ArrayLike, requirements: ArrayLike) -> float:
    """The task scale ``k*``: the largest ``k ≥ 0`` with ``k T ∈ C`` for every requirement
    ``T`` at once (``inf`` with no requirements). One LP: ``max k`` over ``k`` and every
    requirement's weights ``λ_T ≥ 0`` with ``W λ_T = k T`` and each contact's ``Σ λ ≤ 1``."""
    reqs = np.asarray(requirements, dtype=float).reshape(-1, 6)
    if reqs.shape[0] == 0:
        return float("inf")
    w_mat, k, m = _columns(wrenches)
    n, n_req = k * m, reqs.shape[0]
    if n == 0:
        return 0.0
    rows, cols, vals = [], [], []
    w_coo = coo_array(w_mat)
    for t in range(n_req):
        rows.extend(t * 6 + w_coo.row)
        cols.extend(1 + t * n + w_coo.col)
        vals.extend(w_coo.data)
        rows.extend(t * 6 + np.arange(6))
        cols.extend(np.zeros(6, dtype=int))
        vals.extend(-reqs[t])
    a_eq = coo_array((vals, (rows, cols)), shape=(6 * n_req, 1 + n * n_req))
    ub_rows = np.repeat(np.arange(k * n_req), m)
    ub_cols = 1 + np.arange(n * n_req)
    a_ub = coo_array((np.ones(n * n_req), (ub_rows, ub_cols)), shape=(k * n_req, 1 + n * n_req))
    cost = np.zeros(1 + n * n_req)
    cost[0] = -1.0
    res = linprog(
        cost,
        A_ub=a_ub,
        b_ub=np.ones(k * n_req),
        A_eq=a_eq,
        b_eq=np.zeros(6 * n_req),
        bounds=(0, None),
        method="highs",
    )
    if res.status != 0:
        raise RuntimeError(f"the task-scale LP did not solve: {res.message}")
    return max(0.0, float(res.x[0]))
