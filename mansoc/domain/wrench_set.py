"""The contacts' wrench set and the task's distance to it (the default task error).

Conventions: docs/conventions.md, Task error.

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
- :func:`distance_jacobian` — the residuals' first-order change ``∂(T − Π_C(T))/∂q`` with the
  closest point's face held (what the Object Prerogative's Gauss–Newton step linearises);
- :func:`task_scale` — the task scale ``k*``, the largest ``k`` with ``k T ∈ C`` for every
  requirement at once (one LP, HiGHS through scipy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import highspy
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linprog
from scipy.sparse import coo_array

from mansoc.domain import _bindings, kernels
from mansoc.domain.nearest import MET, closest_point

__all__ = [
    "Closest",
    "closest_points",
    "closest_points_qp",
    "distance_gradient",
    "distance_jacobian",
    "scores_of",
    "task_scale",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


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
        return scores_of(self.distances2)[0]

    @property
    def spread(self) -> float:
        """The tie-break ``Σ_T max(|T − Π_C(T)| − MET, 0)``: among grasps with the same error,
        the one whose requirements are each nearer; a requirement within ``MET`` of the set
        counts as met (docs/conventions.md)."""
        return scores_of(self.distances2)[1]

    @property
    def residuals(self) -> FloatArray:
        """``T − Π_C(T)`` per requirement ``(R, 6)``."""
        return np.asarray(self.requirements - self.points, dtype=float)


def scores_of(distances2: ArrayLike) -> tuple[float, float]:
    """The distance error ``Σ_T |T − Π_C(T)|²`` and its tie-break ``Σ_T max(|T − Π_C(T)| −
    MET, 0)`` of squared distances, summed in requirement order (so every path that has the
    distances gives the same bits)."""
    error = 0.0
    spread = 0.0
    for d in np.asarray(distances2, dtype=float).tolist():  # Python floats: no numpy scalars
        error += d
        spread += max(math.sqrt(d) - MET, 0.0)
    return error, spread


def _columns(wrenches: ArrayLike) -> tuple[FloatArray, int, int]:
    w = np.asarray(wrenches, dtype=float)
    if w.ndim != 3 or w.shape[1] != 6:
        raise ValueError(f"contact wrenches must be (k, 6, m), not {w.shape}")
    k, _, m = w.shape
    return np.ascontiguousarray(w.transpose(1, 0, 2).reshape(6, k * m)), k, m


def _closest_compiled(wrenches: ArrayLike, requirements: ArrayLike) -> Closest:
    reqs = np.asarray(requirements, dtype=float).reshape(-1, 6)
    w_mat, k, m = _columns(wrenches)
    d2, points, weights = _bindings.closest_points(w_mat, k, m, reqs)
    return Closest(reqs, d2, points, weights.reshape(-1, k, m))


@kernels.fast_path(_closest_compiled)
def closest_points(wrenches: ArrayLike, requirements: ArrayLike) -> Closest:
    """Each requirement's closest point of the wrench set of contact wrenches ``(k, 6, m)``
    (:func:`mansoc.domain.nearest.closest_point`, compiled where the kernels are in use)."""
    reqs = np.asarray(requirements, dtype=float).reshape(-1, 6)
    w_mat, k, m = _columns(wrenches)
    d2 = np.zeros(reqs.shape[0])
    points = np.zeros((reqs.shape[0], 6))
    weights = np.zeros((reqs.shape[0], k * m))
    for t in range(reqs.shape[0]):
        d2[t] = closest_point(w_mat, k, m, reqs[t], weights[t], points[t])
    return Closest(reqs, d2, points, weights.reshape(-1, k, m))


def closest_points_qp(wrenches: ArrayLike, requirements: ArrayLike) -> Closest:
    """:func:`closest_points` by its definition: ``min |T − W λ|²`` over ``λ ≥ 0`` with each
    contact's ``Σ λ ≤ 1``, one HiGHS QP per requirement."""
    reqs = np.asarray(requirements, dtype=float).reshape(-1, 6)
    w_mat, k, m = _columns(wrenches)
    # A contact's repeated columns (friction 0) add nothing to C and make HiGHS's QP
    # degenerate: each is solved once, its weight reported on the first.
    kept = [
        j * m + c
        for j in range(k)
        for c in range(m)
        if not any(np.array_equal(w_mat[:, j * m + c], w_mat[:, j * m + b]) for b in range(c))
    ]
    owner = [col // m for col in kept]
    n_all, n = k * m, len(kept)
    d2 = np.zeros(reqs.shape[0])
    points = np.zeros((reqs.shape[0], 6))
    weights = np.zeros((reqs.shape[0], n_all))
    # min ½ λᵀ (2 WᵀW) λ − 2 (WᵀT)ᵀ λ (+ |T|²) over λ ≥ 0, one row Σ_c λ_jc ≤ 1 per contact.
    w_kept = w_mat[:, kept]
    gram = 2.0 * (w_kept.T @ w_kept)
    tri = coo_array(np.tril(gram)).tocsc()  # HiGHS takes the lower triangle, column-wise
    rows = coo_array((np.ones(n), (np.array(owner, dtype=int), np.arange(n))), shape=(k, n)).tocsc()
    for t, target in enumerate(reqs):
        lp = highspy.HighsLp()
        lp.num_col_ = n
        lp.num_row_ = k
        lp.col_cost_ = -2.0 * (w_kept.T @ target)
        lp.col_lower_ = np.zeros(n)
        lp.col_upper_ = np.full(n, highspy.kHighsInf)
        lp.row_lower_ = np.full(k, -highspy.kHighsInf)
        lp.row_upper_ = np.ones(k)
        lp.offset_ = float(target @ target)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = rows.indptr.astype(np.int32)
        lp.a_matrix_.index_ = rows.indices.astype(np.int32)
        lp.a_matrix_.value_ = rows.data
        hess = highspy.HighsHessian()
        hess.dim_ = n
        hess.format_ = highspy.HessianFormat.kTriangular
        hess.start_ = tri.indptr.astype(np.int32)
        hess.index_ = tri.indices.astype(np.int32)
        hess.value_ = tri.data
        model = highspy.HighsModel()
        model.lp_ = lp
        model.hessian_ = hess
        solved = _solve(model)
        if solved is None:  # a degenerate Gram HiGHS cycles on: the form with x = T − W λ
            solved = _solve_in_x(w_kept, owner, k, target)
        lam = _feasible(_polish(w_kept, owner, k, target, np.maximum(solved, 0.0)), owner, k)
        weights[t, kept] = lam
        points[t] = w_kept @ lam
        x = target - points[t]
        d2[t] = float(x @ x)
    return Closest(reqs, d2, points, weights.reshape(-1, k, m))


def _feasible(lam: FloatArray, owner: list[int], k: int) -> FloatArray:
    """``lam`` made exactly feasible: a contact whose weights HiGHS left summing above 1 (by
    its tolerance, ~1e-10 on degenerate systems) scaled back to 1 — an infeasible point could
    score below the optimum, and the definition must bound every minimiser from above."""
    own = np.asarray(owner)
    sums = np.bincount(own, weights=lam, minlength=k)
    return np.asarray(lam / np.maximum(sums, 1.0)[own], dtype=float)


def _polish(
    w_kept: FloatArray, owner: list[int], k: int, target: FloatArray, lam: FloatArray
) -> FloatArray:
    """Exact steps from HiGHS's point: :func:`_kkt_step` on its active set, then, while a step
    lowers the objective, another — joining the unused column with the most negative reduced
    cost (one HiGHS's dual tolerance let pass: nearly coincident contacts leave ~1e-8 there)
    when there is one, else on the same set, whose budgets the last step may have exhausted (a
    primal active-set iteration). Every step is kept only when feasible and better."""
    own = np.asarray(owner)
    lam = _kkt_step(w_kept, own, k, target, lam, np.flatnonzero(lam > 0))
    for _ in range(4 * len(owner)):
        column = _most_improving(w_kept, own, k, target, lam)
        support = np.flatnonzero(lam > 0)
        if column is not None:
            support = np.union1d(support, [column])
        stepped = _kkt_step(w_kept, own, k, target, lam, support)
        if stepped is lam:
            break
        lam = stepped
    return lam


def _objective(w_kept: FloatArray, target: FloatArray, lam: FloatArray) -> float:
    e = target - w_kept @ lam
    return float(e @ e)


def _most_improving(
    w_kept: FloatArray, own: IntArray, k: int, target: FloatArray, lam: FloatArray
) -> int | None:
    """The unused column with the most negative reduced cost (a contact at its budget pays its
    multiplier), or None at a KKT point."""
    grad = 2.0 * w_kept.T @ (w_kept @ lam - target)
    sums = np.bincount(own, weights=lam, minlength=k)
    price = np.zeros(k)
    for j in range(k):
        used = (own == j) & (lam > 0)
        if sums[j] > 1.0 - 1e-9 and used.any():
            price[j] = max(0.0, -float(grad[used].min()))
    reduced = grad + price[own]
    reduced[lam > 0] = 0.0
    scale = max(1.0, float(np.abs(grad).max()))
    best = int(np.argmin(reduced))
    return best if reduced[best] < -1e-13 * scale else None


def _kkt_step(
    w_kept: FloatArray,
    own: IntArray,
    k: int,
    target: FloatArray,
    lam: FloatArray,
    support: IntArray,
) -> FloatArray:
    """Towards the least-squares solution over the ``support`` columns, with the contacts
    whose budget is exhausted held at 1 (minimum norm where columns repeat): the whole way when
    that is feasible, else as far as feasibility allows (the objective is convex along the
    way). ``lam`` itself when no better. Solved on W itself, never on its Gram matrix, whose
    condition is W's squared: nearly coincident contacts would be told apart no better than
    HiGHS does."""
    if support.size == 0:
        return lam
    sums = np.bincount(own, weights=lam, minlength=k)
    # A contact at its budget: its first support column takes 1 − Σ the others.
    first: dict[int, int] = {}
    for c in support:
        j = int(own[c])
        if sums[j] > 1.0 - 1e-7:
            first.setdefault(j, int(c))
    free = [int(c) for c in support if int(c) not in first.values()]
    base = w_kept[:, list(first.values())].sum(axis=1)
    cols = np.zeros((6, len(free)))
    for i, c in enumerate(free):
        held = first.get(int(own[c]))
        cols[:, i] = w_kept[:, c] - (w_kept[:, held] if held is not None else 0.0)
    z = np.linalg.lstsq(cols, target - base, rcond=None)[0]
    goal = np.zeros_like(lam)
    goal[free] = z
    for j, c in first.items():
        goal[c] = 1.0 - sum(goal[f] for f in free if int(own[f]) == j)
    step = goal - lam
    reach = 1.0
    for c in np.flatnonzero(step < 0):  # λ ≥ 0
        reach = min(reach, float(lam[c] / -step[c]))
    grow = np.bincount(own, weights=step, minlength=k)
    for jj in np.flatnonzero(grow > 1e-15):  # Σ λ ≤ 1 per contact (a held one stays at 1)
        if int(jj) not in first:
            reach = min(reach, float(max(0.0, 1.0 - sums[jj]) / grow[jj]))
    out = np.maximum(lam + reach * step, 0.0)
    out[np.abs(out) < 1e-15] = 0.0
    if (np.bincount(own, weights=out, minlength=k) > 1.0 + 1e-12).any():
        return lam
    return out if _objective(w_kept, target, out) < _objective(w_kept, target, lam) else lam


_HIGHS_OPTIONS: tuple[tuple[str, bool | int | float], ...] = (
    ("output_flag", False),
    ("qp_iteration_limit", 10_000),
    ("time_limit", 5.0),
    # Its default tolerances (1e-7) leave the optimum ~1e-9 high: the tightest it takes.
    ("primal_feasibility_tolerance", 1e-10),
    ("dual_feasibility_tolerance", 1e-10),
    # Its QP regularises the Hessian by 1e-7, which biases degenerate systems (repeated or
    # nearly parallel columns) by ~1e-9; the definition takes none to speak of.
    ("qp_regularization_value", 1e-14),
)


def _solve(model: highspy.HighsModel) -> FloatArray | None:
    """HiGHS's optimum of ``model``, or None when it does not find one within its limits."""
    h = highspy.Highs()  # type: ignore[no-untyped-call]
    for name, value in _HIGHS_OPTIONS:
        # HiGHS keeps its default for a value out of range and says so only in its status.
        if h.setOptionValue(name, value) != highspy.HighsStatus.kOk:
            raise RuntimeError(f"HiGHS refused the option {name} = {value!r}")
    h.passModel(model)
    h.run()
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return None
    return np.asarray(h.getSolution().col_value, dtype=float)


def _solve_in_x(w_kept: FloatArray, owner: list[int], k: int, target: FloatArray) -> FloatArray:
    """The same QP over ``(x, λ)``: ``min |x|²`` with ``x + W λ = T`` (a Hessian on x alone);
    the weights ``λ``."""
    n = w_kept.shape[1]
    a = np.zeros((6 + k, 6 + n))
    a[:6, :6] = np.eye(6)
    a[:6, 6:] = w_kept
    for col, j in enumerate(owner):
        a[6 + j, 6 + col] = 1.0
    csc = coo_array(a).tocsc()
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
    z = _solve(model)
    if z is None:
        raise RuntimeError("the distance QP did not solve in either form")
    return z[6:]


def distance_gradient(
    closest: Closest, du: ArrayLike, dv: ArrayLike, free: ArrayLike, *, spread: bool = False
) -> FloatArray:
    """The distance error's gradient ``(k, 2)`` in the free contacts' ``(u, v)``, from the
    closest points' weights and the derivative wrenches ``∂w/∂u``, ``∂w/∂v`` ``(k, 6, m)``
    (envelope theorem: the weights stay optimal to first order); with ``spread``, the gradient
    of the tie-break (each term over ``2 |T − Π_C(T)|``, 0 where met: within ``MET``)."""
    free_mask = np.asarray(free, dtype=bool)
    res = closest.residuals  # (R, 6)
    if spread:
        d = np.sqrt(closest.distances2)
        res = res * np.where(d > MET, 1.0 / (2.0 * np.where(d > MET, d, 1.0)), 0.0)[:, None]
    lam = closest.weights  # (R, k, m)
    out = np.zeros((lam.shape[1], 2))
    for q, dw in enumerate((np.asarray(du, dtype=float), np.asarray(dv, dtype=float))):
        # −2 Σ_T Σ_c λ_Tjc r_T · ∂w_jc
        moved = np.einsum("tjc,jic->tji", lam, dw)  # (R, k, 6): (∂W_j) λ_Tj
        out[:, q] = -2.0 * np.einsum("ti,tji->j", res, moved)
    out[~free_mask] = 0.0
    return out


FACE_TOLERANCE = 1e-9
"""Columns whose support values are within this times ``|r|`` and the longest column are tied
(:func:`face_directions`); a face direction shorter than this times the longest column is none."""


def face_directions(closest: Closest, wrenches: ArrayLike) -> FloatArray:
    """Directions ``(R, 6, k·m)`` spanning, for each requirement, the face of ``C`` exposed by
    its residual ``r`` (the face its closest point lies on): ``C``'s face in direction ``r`` is
    the sum of each contact's — the columns ``c`` with the largest ``r · w_c``, and ``0`` if
    that is at most 0. A contact whose face holds ``0`` can scale each of those columns; one
    whose face does not can trade weight between them (their differences). Ties are within
    :data:`FACE_TOLERANCE` of ``|r|`` times the longest column, so that a symmetric grasp's
    exact ties are found whatever the round-off, and a direction counts only if ``r`` is
    orthogonal to it within that tolerance relative to both lengths; unused columns are 0."""
    w = np.asarray(wrenches, dtype=float)
    res = closest.residuals  # (R, 6)
    n_req = res.shape[0]
    k, _, m = w.shape
    scale = float(np.max(np.linalg.norm(w, axis=1), initial=0.0))
    tol = FACE_TOLERANCE * np.linalg.norm(res, axis=1) * scale  # (R,)
    support = np.einsum("ti,jic->tjc", res, w)  # (R, k, m)
    top = np.maximum(support.max(axis=-1, initial=-np.inf), 0.0)  # (R, k)
    tied = support >= (top - tol[:, None])[..., None]
    holds_zero = top <= tol[:, None]  # (R, k)
    first = np.argmax(tied, axis=-1)  # (R, k): each contact's first tied column
    cols = np.broadcast_to(np.swapaxes(w, 1, 2)[None], (n_req, k, m, 6))  # (R, k, m, 6)
    base = np.take_along_axis(cols, first[..., None, None], axis=2)  # (R, k, 1, 6)
    dirs = np.where(holds_zero[..., None, None], cols, cols - base)
    # A tie within the absolute tolerance is a direction of the face only if the residual is
    # orthogonal to it as a direction too (nearly parallel columns, μ → 0, differ by less).
    rnorm = np.linalg.norm(res, axis=1)[:, None, None]
    square = np.abs(np.einsum("ti,tjci->tjc", res, dirs)) <= (
        FACE_TOLERANCE * rnorm * np.linalg.norm(dirs, axis=-1)
    )
    dirs = np.where((tied & square)[..., None], dirs, 0.0)
    return np.ascontiguousarray(np.moveaxis(dirs.reshape(n_req, -1, 6), -1, 1))


def distance_jacobian(
    closest: Closest, wrenches: ArrayLike, du: ArrayLike, dv: ArrayLike, free: ArrayLike
) -> FloatArray:
    """The residuals' first-order change ``∂(T − Π_C(T))/∂(u_j, v_j)`` ``(R, 6, k, 2)`` (0 for
    fixed contacts and for requirements inside ``C``; within ``MET`` of it the residual's
    direction, hence its face, is round-off): moving contact ``j`` moves the closest
    point by ``(∂W_j/∂q) λ*_Tj``, less what sliding along its face absorbs — that motion
    projected onto the face's normal space (:func:`face_directions`). (The residual's motion
    along the face, of the order of ``|r|``, is second order in the error: left out, as
    Gauss–Newton leaves out the residuals' curvature.)"""
    w = np.asarray(wrenches, dtype=float)
    lam = closest.weights  # (R, k, m)
    n_req, k, _ = lam.shape
    moved = np.stack(
        [np.einsum("tjc,jic->tij", lam, np.asarray(d, dtype=float)) for d in (du, dv)], axis=-1
    )  # (R, 6, k, 2)
    moved[:, :, ~np.asarray(free, dtype=bool)] = 0.0
    dirs = face_directions(closest, w)
    scale = float(np.max(np.linalg.norm(w, axis=1), initial=0.0))
    basis, sv, _ = np.linalg.svd(dirs, full_matrices=False)  # (R, 6, 6)
    # A basis vector of a nearly dependent set is round-off: orthogonal to the residual it
    # must still be, as a direction.
    along = np.abs(np.einsum("ti,tib->tb", closest.residuals, basis))
    rnorm = np.linalg.norm(closest.residuals, axis=1)[:, None]
    keep = (sv > FACE_TOLERANCE * scale) & (along <= FACE_TOLERANCE * rnorm)
    basis = basis * keep[:, None, :]
    flat = moved.reshape(n_req, 6, 2 * k)
    normal = flat - basis @ (np.swapaxes(basis, 1, 2) @ flat)
    normal[closest.distances2 <= 0.0] = 0.0
    return np.asarray(-normal.reshape(n_req, 6, k, 2), dtype=float)


def task_scale(wrenches: ArrayLike, requirements: ArrayLike) -> float:
    """The task scale ``k*``: the largest ``k ≥ 0`` with ``k T ∈ C`` for every requirement
    ``T`` at once (``inf`` with no requirements). Each requirement has weights of its own, so
    ``k*`` is the least of each one's ``k_T`` (its largest multiple in C): one LP, ``max Σ k_T``
    over ``k_T ≥ 0`` and every requirement's weights ``λ_T ≥ 0`` with ``W λ_T = k_T T/|T|``
    and each contact's ``Σ λ ≤ 1``; ``k_T`` is then divided by ``|T|``. The unit directions
    keep a requirement of any size (a load of 1e-65) a well-scaled row: HiGHS drops
    coefficients below 1e-9, which would leave such a ``k`` unbounded."""
    reqs = np.asarray(requirements, dtype=float).reshape(-1, 6)
    norms = np.linalg.norm(reqs, axis=1)
    reqs, norms = reqs[norms > 0], norms[norms > 0]
    if reqs.shape[0] == 0:
        return float("inf")
    w_mat, k, m = _columns(wrenches)
    n, n_req = k * m, reqs.shape[0]
    if n == 0:
        return 0.0
    units = reqs / norms[:, None]
    # Rows 6t..6t+5: W λ_t − k_t T_t/|T_t| = 0; columns 0..R−1 are the k_t, then each
    # requirement's n weights.
    w_coo = coo_array(w_mat)
    rows = np.concatenate(
        [np.concatenate([t * 6 + w_coo.row, t * 6 + np.arange(6)]) for t in range(n_req)]
    )
    cols = np.concatenate(
        [np.concatenate([n_req + t * n + w_coo.col, np.full(6, t)]) for t in range(n_req)]
    )
    vals = np.concatenate([np.concatenate([w_coo.data, -units[t]]) for t in range(n_req)])
    a_eq = coo_array((vals, (rows, cols)), shape=(6 * n_req, n_req + n * n_req))
    ub_rows = np.repeat(np.arange(k * n_req), m)
    ub_cols = n_req + np.arange(n * n_req)
    a_ub = coo_array((np.ones(n * n_req), (ub_rows, ub_cols)), shape=(k * n_req, n_req + n * n_req))
    cost = np.zeros(n_req + n * n_req)
    cost[:n_req] = -1.0
    res = linprog(  # type: ignore[call-overload]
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
    return max(0.0, float(np.min(res.x[:n_req] / norms)))
