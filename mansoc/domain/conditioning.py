"""The mathematics of the Conditioning agent's prerogatives, as pure functions.

**Object Prerogative** (:func:`migrate`). The derivative wrench systems ``∂w/∂u``, ``∂w/∂v`` give
a first-order model of how each contact's wrench columns change as its site moves over the
surface (the paper's Figure 2(b)). The task error is differentiated through that model,
analytically (:func:`error_gradient`, in time linear in the number of contacts; the central
differences of the defined error at ``W ± h ∂W/∂q``, :func:`error_gradient_fd`, check it),
which gives the error gradient expressed in the derivative wrenches.

Under the distance error the migration first takes a **Gauss–Newton** step (``descent=
"gauss_newton"``, the default): the distance error is a sum of squared residuals
``r_T = T − Π_C(T)``, and moving a contact moves each closest point by ``(∂W/∂q) λ*`` less what
sliding over the face ``r_T`` exposes absorbs (:func:`wrench_set.distance_jacobian`); the step
is the minimum-norm least-squares solution of ``r_T + J_T Δs = 0`` (:func:`gauss_newton_solve`).
It is tried whole (no site more than :data:`TRUST_LIMIT` ``max_step``), halved until the
defined error goes down and ``accept`` passes, and a whole step that lowers the error is
lengthened ×2 while that lowers it further — the model knows only the residuals' own
curvature. Where it finds nothing, or with ``descent="steepest"`` (and always for the paper's
error, which has no residuals), the
steepest-descent step in surface arc length (so ``u`` and ``v`` are commensurate), scaled
so that no site travels more than ``max_step`` metres, and then accepted only if the **defined**
error at the new sites (recomputed exactly, not linearised) is lower and the caller's
``accept`` check passes (the finger can reach). A backtracking search halves the step. The
distance error has plateaus (one contact under a load: 29/3 over ±26° about +y). Down the
error's own gradient a step counts only if it lowers the error (beyond the tolerance of
:mod:`mansoc.domain.decisions`); when none does (the gradient vanishes, is round-off at a
plateau's edge, or every step overshoots a narrow valley) the tie-break's gradient is searched
next, its candidates compared lexicographically — the error, then ``Σ_T |T − Π_C(T)|``. (A
step down the error's slope accepted for a tie-break a hair lower zigzagged across fig4's
valley in ``v`` at the smallest step, 500 iterations from (10°, 2.5 cm).) When
neither helps, the prerogative has stalled — the paper's local minimum — and says so, unless a
sharp feature hides a lower error beyond it: :func:`cross` carries a free contact across a
mesh's crease and descends from there.

**Hand Prerogative** (:func:`hand_displacements`). The hand frame is moved by virtual
displacements of ± a step along each of the six axes. Before the object converges, candidates
are scored by the fingers' weighted indices; after, by the compliance task error
(:mod:`mansoc.domain.compliance`).

Each function here has one numpy definition; where the compiled kernels know the object, a fast
path from the sites alone (:func:`mansoc.domain.kernels.fast_path` decides which runs).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mansoc.domain import _bindings, kernel_args, kernels
from mansoc.domain.contact import RANK_TOLERANCE, wrench_matrix
from mansoc.domain.decisions import improves, tolerance
from mansoc.domain.geometry import Transform, axis_rotation
from mansoc.domain.grasp import ContactSystem
from mansoc.domain.nearest import MET
from mansoc.domain.task import Task, column_max, evaluate_task
from mansoc.domain.wrench_set import (
    FACE_TOLERANCE,
    closest_points,
    distance_gradient,
    distance_jacobian,
    scores_of,
)

__all__ = [
    "DISPLACEMENT_LABELS",
    "TRUST_LIMIT",
    "Migration",
    "TaskReport",
    "contact_points",
    "cross",
    "displacement_arrays",
    "distance_residuals",
    "error_gradient",
    "error_gradient_fd",
    "gauss_newton_solve",
    "hand_displacements",
    "migrate",
    "task_report",
]

FloatArray = NDArray[np.float64]

_H = 1e-6
_FLAT = 1e-12  # a gradient norm (per metre of travel) below this is round-off: no direction


@dataclass(frozen=True, eq=False)
class Migration:
    """One Object Prerogative step: the new contact system, its error, and what happened."""

    contacts: ContactSystem
    error: float
    improved: bool
    step: float  # the largest site displacement taken (m); 0 when stalled
    gradient_norm: float
    limited: bool  # the accept check (reach) cut the step short at least once


def _gradient_compiled(
    cs: ContactSystem, task: Task, free: Sequence[bool], *, spread: bool = False
) -> FloatArray | kernels.Declined:
    reqs = task.requirements()
    idx = np.array([i for i, f in enumerate(free) if f], dtype=np.intp)
    if len(cs) == 0 or reqs.shape[0] == 0 or not idx.size:
        return kernels.DECLINED
    sites = kernel_args.site_model(cs.obj)
    if sites is not None:  # the wrench systems from the sites, without frames
        w, dwu, dwv = _bindings.surface_wrench_systems(sites, cs.u, cs.v, derivatives=True)
    else:
        w = np.asarray(cs.wrenches, dtype=float)
        dwu, dwv = cs.wrench_derivatives
    if task.distance:
        return _bindings.distance_gradient(w, dwu, dwv, idx, reqs, spread=spread)
    return _bindings.error_gradient(w, dwu, dwv, idx, reqs, RANK_TOLERANCE)


@kernels.fast_path(_gradient_compiled)
def error_gradient(
    cs: ContactSystem, task: Task, free: Sequence[bool], *, spread: bool = False
) -> FloatArray:
    """``∂error/∂(u_i, v_i)`` ``(k, 2)`` through the derivative wrench model (0 for fixed).

    The distance error's is the envelope theorem's (:func:`wrench_set.distance_gradient`); with
    ``spread``, its tie-break's ``Σ_T max(|T − Π_C(T)| − MET, 0)``. The paper's is
    :func:`_paper_gradient`.
    Agrees with central differences of the defined error (:func:`error_gradient_fd`) away from
    the kinks of the max/min terms.
    """
    k = len(cs)
    reqs = task.requirements()
    idx = [i for i, f in enumerate(free) if f]
    if k == 0 or reqs.shape[0] == 0 or not idx:
        return np.zeros((k, 2))
    w = np.asarray(cs.wrenches, dtype=float)  # (k, 6, m)
    dwu, dwv = cs.wrench_derivatives
    if task.distance:
        return distance_gradient(closest_points(w, reqs), dwu, dwv, free, spread=spread)
    return _paper_gradient(w, dwu, dwv, np.array(idx), reqs)


def _paper_gradient(
    w: FloatArray, dwu: FloatArray, dwv: FloatArray, cs_idx: NDArray[np.intp], reqs: FloatArray
) -> FloatArray:
    """The paper's error's gradient, analytic, in time linear in the number of contacts:
    moving contact ``c`` by ``dq`` changes its columns by ``∂W_c/∂q dq``, hence ``G = W Wᵀ`` by
    the 6 × 6 ``dG = D Wcᵀ + Wc Dᵀ``; the basis vectors follow first-order eigenvector
    perturbation ``db_i = Σ_j u_j (u_jᵀ dG u_i) / (λ_i − λ_j)``; each capability changes through
    its direction (its subgradient, the sum of the active columns) and through contact ``c``'s
    own active column; ``min(cap, |T·b|)`` takes the derivative of whichever side is smaller."""
    k = w.shape[0]
    grad = np.zeros((k, 2))
    a = wrench_matrix(w)
    u, sv, _ = np.linalg.svd(a, full_matrices=True)  # u: (6, 6)
    if sv.size == 0 or sv[0] <= 0:
        return grad
    lam = np.zeros(6)
    lam[: sv.size] = sv**2
    keep = np.zeros(6, dtype=bool)
    keep[: sv.size] = sv > RANK_TOLERANCE * sv[0]
    basis = u[:, keep]  # (6, r), as wrench_basis
    proj = reqs @ basis  # (R, r)
    sgn = np.sign(proj)
    dirs = sgn[..., None] * basis.T[None, :, :]  # (R, r, 6)
    n_req, rank = dirs.shape[:2]
    m = w.shape[2]
    columns = np.moveaxis(w, 1, 0).reshape(6, k * m)
    colproj = (dirs.reshape(-1, 6) @ columns).reshape(n_req, rank, k, m)
    kstar = colproj.argmax(axis=-1)  # (R, r, k): each contact's best column
    best = column_max(colproj)  # its projection (the value at kstar)
    active = best > 0
    cap = np.sum(np.where(active, best, 0.0), axis=-1)  # (R, r)
    mag = np.minimum(cap, np.abs(proj))
    use_cap = cap < np.abs(proj)
    resid = reqs - (sgn * mag) @ basis.T
    wt = np.swapaxes(w, 1, 2)  # (k, m, 6)
    chosen = wt[np.arange(k)[None, None, :], kstar]  # (R, r, k, 6)
    subgrad = (active[..., None, :].astype(float) @ chosen)[..., 0, :]  # (R, r, 6)
    # All perturbations at once: contact c, coordinate q.
    d = np.stack([dwu[cs_idx], dwv[cs_idx]], axis=1)  # (n, 2, 6, m)
    wc = w[cs_idx][:, None]  # (n, 1, 6, m)
    dg = d @ np.swapaxes(wc, -1, -2)
    dg = dg + np.swapaxes(dg, -1, -2)  # (n, 2, 6, 6)
    m_ = u.T @ dg @ basis  # u_jᵀ dG u_i (matmuls throughout: einsum misses BLAS here)
    denom = lam[keep][None, :] - lam[:, None]  # (6, r): λ_i − λ_j
    ok = np.abs(denom) > 1e-12 * lam[0]
    coef = np.where(ok, m_ / np.where(ok, denom, 1.0), 0.0)
    db = u @ coef  # (n, 2, 6, r)
    dabsp = sgn * (reqs @ db)
    # Each moving contact's own active column moves too: ∂(dir · w_c,k*) along its derivative.
    own_cols = np.swapaxes(d, -1, -2)  # (n, 2, m, 6)
    ks = np.moveaxis(kstar[:, :, cs_idx], -1, 0)  # (n, R, r)
    cols = own_cols[np.arange(len(cs_idx))[:, None, None], :, ks]  # (n, R, r, 2, 6)
    own = np.sum(dirs[None, :, :, None, :] * cols, axis=-1)  # (n, R, r, 2)
    own = np.where(np.moveaxis(active[:, :, cs_idx], -1, 0)[..., None], own, 0.0)
    own_term = np.moveaxis(own, -1, 1)  # (n, 2, R, r)
    db_t = np.swapaxes(db, -1, -2)  # (n, 2, r, 6)
    dcap = sgn * np.sum(subgrad * db_t[:, :, None], axis=-1) + own_term
    dmag = np.where(use_cap, dcap, dabsp)
    dres = -((sgn * dmag) @ basis.T + (sgn * mag) @ db_t)  # (n, 2, R, 6)
    grad[cs_idx] = 2.0 * np.sum(dres * resid, axis=(-2, -1))
    return grad


def error_gradient_fd(cs: ContactSystem, task: Task, free: Sequence[bool]) -> FloatArray:
    """The same gradient by central differences of the defined error at ``W ± h ∂W/∂q``
    (two task evaluations per coordinate: quadratic in the number of contacts)."""
    w = cs.wrenches
    dwu, dwv = cs.wrench_derivatives
    grad = np.zeros((len(cs), 2))
    for i, is_free in enumerate(free):
        if not is_free:
            continue
        for j, dw in enumerate((dwu, dwv)):
            plus, minus = w.copy(), w.copy()
            plus[i] += _H * dw[i]
            minus[i] -= _H * dw[i]
            grad[i, j] = (evaluate_task(plus, task).error - evaluate_task(minus, task).error) / (
                2 * _H
            )
    return grad


def _sites_compiled(
    cs: ContactSystem,
) -> tuple[FloatArray, FloatArray, FloatArray] | kernels.Declined:
    sites = kernel_args.site_model(cs.obj)
    if sites is None:
        return kernels.DECLINED
    return _bindings.surface_sites(sites, cs.u, cs.v)


@kernels.fast_path(_sites_compiled)
def contact_sites(cs: ContactSystem) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The contacts' points and inward normals ``(k, 3)`` and ``|∂p/∂u|``, ``|∂p/∂v|``
    ``(k, 2)`` (from the sites alone where the kernels know the object: no frames built)."""
    f = cs.frame
    metric = np.stack([np.linalg.norm(f.p_u, axis=-1), np.linalg.norm(f.p_v, axis=-1)], axis=-1)
    return f.p, f.n, metric


def _arc_metric(cs: ContactSystem) -> FloatArray:
    """``|∂p/∂u|`` and ``|∂p/∂v|`` per contact ``(k, 2)``, floored away from zero (poles)."""
    scale = cs.obj.surface.characteristic_radius
    return np.asarray(np.maximum(contact_sites(cs)[2], 1e-6 * scale), dtype=float)


def contact_points(cs: ContactSystem) -> tuple[FloatArray, FloatArray]:
    """The contacts' points and inward normals ``(k, 3)`` (:func:`contact_sites`)."""
    p, n, _ = contact_sites(cs)
    return p, n


@dataclass(frozen=True)
class TaskReport:
    """What is reported of a contact system's task error: the error ``Σ_T |E(T)|²``, the rank
    of its wrench span and each requirement's ``|E(T)|²``."""

    error: float
    rank: int
    residual_norms2: FloatArray


def _report_compiled(cs: ContactSystem, task: Task) -> TaskReport | kernels.Declined:
    reqs = task.requirements()
    if not (reqs.shape[0] and len(cs)):
        return kernels.DECLINED
    sites = kernel_args.site_model(cs.obj)
    if sites is not None:
        if task.distance:
            return TaskReport(
                *_bindings.surface_distance_evaluation(sites, cs.u, cs.v, reqs, RANK_TOLERANCE)
            )
        out = _bindings.surface_task_evaluation(sites, cs.u, cs.v, reqs, RANK_TOLERANCE)
        return out if isinstance(out, kernels.Declined) else TaskReport(*out)
    if task.distance:
        return TaskReport(*_bindings.distance_evaluation(cs.wrenches, reqs, RANK_TOLERANCE))
    return kernels.DECLINED


@kernels.fast_path(_report_compiled)
def task_report(cs: ContactSystem, task: Task) -> TaskReport:
    """:class:`TaskReport` of ``cs`` (compiled from its sites where the kernels know the
    object and, for the paper's error, the span's basis is well set)."""
    ev = cs.evaluate(task)
    return TaskReport(ev.error, ev.rank, ev.residual_norms2)


def _scores_compiled(cs: ContactSystem, task: Task) -> tuple[float, float] | kernels.Declined:
    reqs = task.requirements()
    if not (reqs.shape[0] and len(cs)):
        return kernels.DECLINED
    sites = kernel_args.site_model(cs.obj)
    if task.distance:
        if sites is None:
            return kernels.DECLINED
        return _bindings.surface_distance_error(sites, cs.u, cs.v, reqs)
    if sites is not None:
        return kernels.DECLINED  # task_report's fast path, from the sites
    error = _bindings.task_error(cs.wrenches, reqs, RANK_TOLERANCE)
    return error if isinstance(error, kernels.Declined) else (error, 0.0)


@kernels.fast_path(_scores_compiled)
def _candidate_scores(cs: ContactSystem, task: Task) -> tuple[float, float]:
    """A line-search candidate's task error and tie-break (:func:`task_report`'s error; for the
    distance error also ``Σ_T |T − Π_C(T)|``, else 0) — compiled from the sites where the
    kernels know the object, so a rejected candidate never builds its frames."""
    reqs = task.requirements()
    if task.distance and reqs.shape[0] and len(cs):
        return scores_of(closest_points(cs.wrenches, reqs).distances2)
    return task_report(cs, task).error, 0.0


SITE_GRID = 2.0**-30
"""Migrated sites lie on this grid (rad and m, about 1e-9): see :func:`_snap`."""


_PER_GRID = 2.0**30


def _snap(x: FloatArray) -> FloatArray:
    """``x`` rounded to :data:`SITE_GRID`. A fixed-length steepest-descent step can amplify a
    perturbation several times per iteration (fig10 at the edge of reach: ×2 to ×8 over its
    first fifteen steps), so the last-bit differences between kernel paths or BLAS builds grew
    into 1e-11 m of site and 2e-9 of error; rounded each step, they vanish before they grow."""
    return np.asarray(np.rint(x * _PER_GRID) * SITE_GRID, dtype=float)  # 2^30: exact


def _better(new: tuple[float, float], old: tuple[float, float]) -> bool:
    """Lexicographic, with the decisions' tolerance (docs/conventions.md, Decisions): a lower
    error, or a tied error and a lower tie-break."""
    if improves(new[0], old[0]):
        return True
    return not improves(old[0], new[0]) and improves(new[1], old[1])


def _residuals_compiled(
    cs: ContactSystem, task: Task, free: Sequence[bool]
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray] | kernels.Declined:
    reqs = task.requirements()
    idx = np.array([i for i, f in enumerate(free) if f], dtype=np.intp)
    sites = kernel_args.site_model(cs.obj)
    if sites is not None:  # from the sites, without frames
        return _bindings.surface_distance_jacobian(sites, cs.u, cs.v, idx, reqs, FACE_TOLERANCE)
    dwu, dwv = cs.wrench_derivatives
    return _bindings.distance_jacobian(cs.wrenches, dwu, dwv, idx, reqs, FACE_TOLERANCE)


@kernels.fast_path(_residuals_compiled)
def distance_residuals(
    cs: ContactSystem, task: Task, free: Sequence[bool]
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The distance error's residuals ``T − Π_C(T)`` ``(R, 6)``, their face-held derivatives in
    the free contacts' ``(u, v)`` ``(R, 6, k, 2)`` (:func:`wrench_set.distance_jacobian`), the
    squared distances ``(R,)`` and the error's gradient ``(k, 2)``
    (:func:`wrench_set.distance_gradient`): ``(jacobian, residuals, distances2, gradient)``."""
    w = cs.wrenches
    near = closest_points(w, task.requirements())
    dwu, dwv = cs.wrench_derivatives
    jac = distance_jacobian(near, w, dwu, dwv, free)
    return jac, near.residuals, near.distances2, distance_gradient(near, dwu, dwv, free)


GN_CUTOFF = 1e-12
"""Eigenvalues of the Gauss–Newton normal matrix at most this times the largest are dropped
(singular values below 1e-6 of the largest: the pseudo-inverse's minimum-norm step)."""


def _solve_compiled(
    jac: FloatArray, res: FloatArray, d2: FloatArray, metric: FloatArray
) -> FloatArray:
    return _bindings.gauss_newton_solve(jac, res, d2, metric, GN_CUTOFF)


@kernels.fast_path(_solve_compiled)
def gauss_newton_solve(
    jac: FloatArray, res: FloatArray, d2: FloatArray, metric: FloatArray
) -> FloatArray:
    """The Gauss–Newton step ``(k, 2)`` in metres of surface travel: the minimum-norm least
    squares solution of ``r_T + J_T Δs = 0`` over the requirements not met (farther than
    ``MET`` from ``C``), ``J_T`` the residuals' face-held derivatives per metre
    (:func:`distance_residuals`), from the normal equations' pseudo-inverse
    (:data:`GN_CUTOFF`). A fixed contact's coordinates (columns of zeros) take no part."""
    k = metric.shape[0]
    a = (jac / metric[None, None]).reshape(-1, 2 * k)
    b = -res.reshape(-1)
    live = np.repeat(d2 > MET * MET, 6)
    used = np.any(a != 0.0, axis=0)
    a, b = a[live][:, used], b[live]
    vals, vecs = np.linalg.eigh(a.T @ a)
    sol = np.zeros(2 * k)
    if vals.size and vals[-1] > 0:
        keep = vals > GN_CUTOFF * vals[-1]
        sol[used] = vecs[:, keep] @ ((vecs[:, keep].T @ (b @ a)) / vals[keep])
    return sol.reshape(k, 2)


def _gn_compiled(
    cs: ContactSystem, task: Task, free: Sequence[bool], metric: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray] | kernels.Declined:
    sites = kernel_args.site_model(cs.obj)
    if sites is None:
        return kernels.DECLINED
    idx = np.array([i for i, f in enumerate(free) if f], dtype=np.intp)
    return _bindings.surface_gauss_newton(
        sites, cs.u, cs.v, idx, task.requirements(), FACE_TOLERANCE, metric, GN_CUTOFF
    )


@kernels.fast_path(_gn_compiled)
def _gauss_newton(
    cs: ContactSystem, task: Task, free: Sequence[bool], metric: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`gauss_newton_solve` of :func:`distance_residuals`: the step per metre, the
    error's gradient per site coordinate and the squared distances (one compiled call from the
    sites where the kernels know the object)."""
    jac, res, d2, grad = distance_residuals(cs, task, free)
    return gauss_newton_solve(jac, res, d2, metric), grad, d2


TRUST_LIMIT = 32.0
"""A Gauss–Newton step moves no site more than this many ``max_step`` (``object_step``): the
derivative wrench model is first-order, and on a mesh its faces are small."""


def migrate(
    cs: ContactSystem,
    task: Task,
    free: Sequence[bool],
    *,
    max_step: float,
    min_step: float | None = None,
    accept: Callable[[ContactSystem], bool] | None = None,
    descent: str = "gauss_newton",
) -> Migration:
    """One reach-limited migration of the free contacts (see module doc): steepest descent
    moves no site more than ``max_step``, Gauss–Newton no more than :data:`TRUST_LIMIT` times
    it."""
    metric = _arc_metric(cs)
    limited = False

    def moved(delta_arc: FloatArray) -> ContactSystem:
        delta = delta_arc / metric  # back to (du, dv)
        u, v = cs.obj.surface.clamp(_snap(cs.u + delta[:, 0]), _snap(cs.v + delta[:, 1]))
        return cs.moved(u, v)

    gnorm = 0.0
    if not (task.distance and descent == "gauss_newton"):
        current = _candidate_scores(cs, task)
    else:
        gn, grad, d2 = _gauss_newton(cs, task, free, metric)
        g_arc = grad / metric
        current = scores_of(d2)  # the same bits as _candidate_scores
        gnorm = float(np.linalg.norm(g_arc, axis=1).max()) if g_arc.size else 0.0
        length = float(np.linalg.norm(gn, axis=1).max()) if gn.size else 0.0
        limit = TRUST_LIMIT * max_step
        if length > _FLAT * cs.obj.surface.characteristic_radius:
            direction = gn / length
            step = min(length, limit)
            floor = step / 64
            first = step < limit  # the whole Gauss–Newton step: it may be lengthened
            while step >= floor:
                candidate = moved(step * direction)
                scores = _candidate_scores(candidate, task)
                if improves(scores[0], current[0]):
                    if accept is None or accept(candidate):
                        # Taken whole: the step may have been too short (the model's curvature
                        # is the residuals' alone), so longer ones are tried while they lower it.
                        while first and scores[0] > 0 and 2 * step <= limit + tolerance(limit):
                            longer = moved(2 * step * direction)
                            more = _candidate_scores(longer, task)
                            if not improves(more[0], scores[0]) or not (
                                accept is None or accept(longer)
                            ):
                                break
                            candidate, scores, step = longer, more, 2 * step
                        return Migration(candidate, scores[0], True, step, gnorm, limited)
                    limited = True
                step /= 2
                first = False
    # Down the error's gradient; where that finds no improvement — a plateau of the distance
    # error, or its edge, where the error's slope is round-off — down the tie-break's.
    for spread in (False, True) if task.distance else (False,):
        grad = error_gradient(cs, task, free, spread=spread)
        g_arc = grad / metric  # gradient per metre of surface travel
        travel = np.linalg.norm(g_arc, axis=1)
        norm = float(travel.max()) if travel.size else 0.0
        if not spread:
            gnorm = norm
        if norm <= _FLAT:
            continue
        direction = -g_arc / norm  # the fastest site moves one metre per unit step
        floor = max_step / 64 if min_step is None else min_step
        step = max_step
        while step >= floor:
            candidate = moved(step * direction)
            scores = _candidate_scores(candidate, task)
            # Down the error's own slope only a lower error counts: a step it overshoots,
            # with the error tied and the tie-break a hair lower, would zigzag at the floor.
            if improves(scores[0], current[0]) if not spread else _better(scores, current):
                if accept is None or accept(candidate):
                    return Migration(candidate, scores[0], True, step, gnorm, limited)
                limited = True
            step /= 2
    return Migration(cs, current[0], False, 0.0, gnorm, limited)


CROSSING_DESCENT = 32
"""At most this many migration steps from a crossing to lower the error (:func:`cross`)."""


def cross(
    cs: ContactSystem,
    task: Task,
    free: Sequence[bool],
    *,
    max_step: float,
    accept: Callable[[ContactSystem], bool] | None = None,
    descent: str = "gauss_newton",
) -> Migration:
    """Where :func:`migrate` has stalled, carry a free contact across a sharp feature (a
    mesh's crease, which its gradient does not see across): each free contact's
    :meth:`~mansoc.domain.grasp.ContactSystem.crossings`, in order, is descended by
    :func:`migrate` until its error is lower than the stalled one (the decisions' tolerance),
    for at most :data:`CROSSING_DESCENT` steps; the first that gets there is taken — the
    crossing and its descent as one step. ``improved`` is False when none does."""
    current = _candidate_scores(cs, task)
    limited = False
    for i in (i for i, f in enumerate(free) if f):
        for start in cs.crossings(i):
            if accept is not None and not accept(start):
                limited = True
                continue
            at, scores = start, _candidate_scores(start, task)
            for steps in range(CROSSING_DESCENT + 1):  # judged at the crossing and each step
                if _better(scores, current):
                    moved = float(np.max(np.linalg.norm(at.frame.p - cs.frame.p, axis=1)))
                    return Migration(at, scores[0], True, moved, 0.0, limited)
                if steps == CROSSING_DESCENT:
                    break
                step = migrate(at, task, free, max_step=max_step, accept=accept, descent=descent)
                if not step.improved:
                    break
                at, scores = step.contacts, _candidate_scores(step.contacts, task)
    return Migration(cs, current[0], False, 0.0, 0.0, limited)


DISPLACEMENT_LABELS = tuple(
    f"{sign}{name}" for name in ("x", "y", "z", "rx", "ry", "rz") for sign in "+-"
)
"""The twelve virtual displacements' names, in the order of :func:`hand_displacements`."""


def hand_displacements(
    frame: Transform, translation_step: float, rotation_step: float
) -> list[tuple[str, Transform]]:
    """The twelve virtual displacements: ± a step along x, y, z and about x, y, z (object axes).

    Rotations turn the hand about its own origin.
    """
    out: list[tuple[str, Transform]] = []
    for axis, label in enumerate(DISPLACEMENT_LABELS):
        twist = np.zeros(6)
        twist[axis // 2] = (1.0 if axis % 2 == 0 else -1.0) * (
            translation_step if axis < 6 else rotation_step
        )
        out.append((label, frame.displaced(twist)))
    return out


def displacement_arrays(
    frame: Transform, translation_step: float, rotation_step: float
) -> tuple[FloatArray, FloatArray]:
    """:func:`hand_displacements` as rotations ``(12, 3, 3)`` and origins ``(12, 3)`` (what
    :meth:`Transform.displaced` gives for each twist, without a transform per frame)."""
    rotations = np.empty((12, 3, 3))
    rotations[:6] = frame.rotation
    rotations[6:] = _turns(rotation_step) @ frame.rotation
    return rotations, frame.translation + _shifts(translation_step)


@functools.lru_cache(maxsize=64)
def _turns(angle: float) -> FloatArray:
    """The six axis rotations ``±angle`` about x, y, z (the steps change seldom: halved)."""
    turns = np.array([axis_rotation(axis, a) for axis in range(3) for a in (angle, -angle)])
    turns.setflags(write=False)
    return turns


@functools.lru_cache(maxsize=64)
def _shifts(step: float) -> FloatArray:
    """The twelve displacements' origin offsets: ``±step`` along x, y, z, then none."""
    shifts = np.zeros((12, 3))
    rows = np.arange(6)
    shifts[rows, rows // 2] = np.tile([step, -step], 3)
    shifts.setflags(write=False)
    return shifts
