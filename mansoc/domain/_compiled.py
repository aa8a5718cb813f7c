"""The numba source of :mod:`mansoc.domain.kernels` (imported only through it).

Each function restates, row by row, a computation whose definition is the numpy code named in
its docstring; the tests hold the two equal to round-off.
"""

from __future__ import annotations

import math
import sys
import types
from collections.abc import Callable, Iterable
from typing import Any

import numba
import numpy as np

from mansoc.domain import arm, nearest
from mansoc.domain.nearest import MET

_jit = numba.njit(cache=True, error_model="numpy")


def _with_helpers(fn: Callable[..., Any], helpers: Iterable[str]) -> Any:
    """``fn`` (plain scalar Python, the numpy path's own) compiled with the functions of its
    module that it calls (``helpers``): copies of them all whose globals name the compiled
    copies, so the plain functions stay plain."""
    scope = dict(fn.__globals__)
    for name in helpers:
        f = scope[name]
        scope[name] = _jit(types.FunctionType(f.__code__, scope, f.__name__, f.__defaults__))
    return _jit(types.FunctionType(fn.__code__, scope, fn.__name__, fn.__defaults__))


reach_margins = _with_helpers(arm.reach_margins_loop, arm.REACH_HELPERS)
"""``Puma560.reach_margins``: its scalar restatement ``arm.reach_margins_loop``, compiled."""


@_jit
def _tip_jac(th, links, a0, tip, jac):  # type: ignore[no-untyped-def]
    """``FingerModel.tip_and_jacobian_many`` for one posture, into ``tip`` (3,), ``jac``
    (3, 4)."""
    p1 = th[1]
    p2 = p1 + th[2]
    p3 = p2 + th[3]
    c1, c2, c3 = links[0] * math.cos(p1), links[1] * math.cos(p2), links[2] * math.cos(p3)
    s1, s2, s3 = links[0] * math.sin(p1), links[1] * math.sin(p2), links[2] * math.sin(p3)
    dh0, dh1, dh2 = c3 + c2 + c1, c3 + c2, c3
    dr0, dr1, dr2 = s3 + s2 + s1, s3 + s2, s3
    r = a0 + dh0
    ca, sa = math.cos(th[0]), math.sin(th[0])
    tip[0], tip[1], tip[2] = r * ca, r * sa, dr0
    jac[0, 0], jac[1, 0], jac[2, 0] = -r * sa, r * ca, 0.0
    jac[0, 1], jac[1, 1], jac[2, 1] = dr0 * -ca, dr0 * -sa, dh0
    jac[0, 2], jac[1, 2], jac[2, 2] = dr1 * -ca, dr1 * -sa, dh1
    jac[0, 3], jac[1, 3], jac[2, 3] = dr2 * -ca, dr2 * -sa, dh2


@_jit
def _jjt(jac, a):  # type: ignore[no-untyped-def]
    for i in range(3):
        for j in range(i, 3):
            s = 0.0
            for q in range(4):
                s += jac[i, q] * jac[j, q]
            a[i, j] = s
            a[j, i] = s


@_jit
def _product_into(a, b, out):  # type: ignore[no-untyped-def]
    """``out = a @ b``, each entry summed in index order."""
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            acc = 0.0
            for k in range(a.shape[1]):
                acc += a[i, k] * b[k, j]
            out[i, j] = acc


@_jit
def _det3(a):  # type: ignore[no-untyped-def]
    return (
        a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1])
        - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
        + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0])
    )


@_jit
def _cholesky(a, low):  # type: ignore[no-untyped-def]
    """The lower Cholesky factor of a symmetric 3 × 3 ``a`` into ``low``; False if a pivot is
    not positive (``a`` not positive definite to round-off)."""
    d0 = a[0, 0]
    if not d0 > 0:
        return False
    low[0, 0] = math.sqrt(d0)
    low[1, 0] = a[1, 0] / low[0, 0]
    low[2, 0] = a[2, 0] / low[0, 0]
    d1 = a[1, 1] - low[1, 0] * low[1, 0]
    if not d1 > 0:
        return False
    low[1, 1] = math.sqrt(d1)
    low[2, 1] = (a[2, 1] - low[2, 0] * low[1, 0]) / low[1, 1]
    d2 = a[2, 2] - low[2, 0] * low[2, 0] - low[2, 1] * low[2, 1]
    if not d2 > 0:
        return False
    low[2, 2] = math.sqrt(d2)
    return True


@_jit
def _forward(low, g, z):  # type: ignore[no-untyped-def]
    """``z = L⁻¹ g`` for a lower-triangular 3 × 3 ``L``."""
    z[0] = g[0] / low[0, 0]
    z[1] = (g[1] - low[1, 0] * z[0]) / low[1, 1]
    z[2] = (g[2] - low[2, 0] * z[0] - low[2, 1] * z[1]) / low[2, 2]


@_jit
def _spd_solve(a, e, y, low, z):  # type: ignore[no-untyped-def]
    """``y = a⁻¹ e`` for a symmetric positive definite 3 × 3 ``a`` (Cholesky; LU if a pivot
    fails, as ``np.linalg.solve`` would do); ``low`` (3, 3) and ``z`` (3,) are scratch."""
    if not _cholesky(a, low):
        y[:] = np.linalg.solve(a, e)
        return
    _forward(low, e, z)
    y[2] = z[2] / low[2, 2]
    y[1] = (z[1] - low[2, 1] * y[2]) / low[1, 1]
    y[0] = (z[0] - low[1, 0] * y[1] - low[2, 0] * y[2]) / low[0, 0]


@_jit
def _newton_scratch():  # type: ignore[no-untyped-def]
    """Scratch for :func:`_newton`: tip (3,), Jacobian (3, 4), J Jᵀ (3, 3), error, solution,
    forward-substitution (3,) and Cholesky factor (3, 3)."""
    return (
        np.empty(3),
        np.empty((3, 4)),
        np.empty((3, 3)),
        np.empty(3),
        np.empty(3),
        np.empty(3),
        np.zeros((3, 3)),
    )


@_jit
def _newton(th, goal, links, a0, jmin, jmax, steps, tol, tip, jac, a, e, y, z, low):  # type: ignore[no-untyped-def]
    """Damped Newton steps ``θ ← θ + Jᵀ (J Jᵀ + λI)⁻¹ e`` (λ = 1e-10) of ``th``, in place and
    within the joint ranges, toward fingertip ``goal`` until ``|e| < tol`` or ``steps``; leaves
    ``tip``, ``jac`` at the final posture and returns ``|e|`` (``a``, ``e``, ``y``, ``z``,
    ``low`` are scratch)."""
    _tip_jac(th, links, a0, tip, jac)
    for i in range(3):
        e[i] = goal[i] - tip[i]
    for _ in range(steps):
        if math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) < tol:
            break
        _jjt(jac, a)
        for i in range(3):
            a[i, i] += 1e-10
        _spd_solve(a, e, y, low, z)
        for q in range(4):
            step = jac[0, q] * y[0] + jac[1, q] * y[1] + jac[2, q] * y[2]
            th[q] = min(max(th[q] + step, jmin[q]), jmax[q])
        _tip_jac(th, links, a0, tip, jac)
        for i in range(3):
            e[i] = goal[i] - tip[i]
    return math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])


@_jit
def _weight(th, jmin, jmax, jnom):  # type: ignore[no-untyped-def]
    """``FingerModel.joint_limit_weight``: the raised cosine of the strain."""
    s = 0.0
    for q in range(4):
        s += ((th[q] - jnom[q]) / (jmax[q] - jmin[q])) ** 2
    return (math.cos(math.pi * s) + 1.0) / 2.0 if s <= 1.0 else 0.0


@_jit
def _seed_bin(p, origin, bin_size, grid_index, max_index):  # type: ignore[no-untyped-def]
    """The workspace seed for point ``p``: the nearest reachable of the 27 bins around it, by
    distance rounded to 1e-3 bins, ties by index; (-1, -1, -1) when none is reachable."""
    sh0, sh1, sh2 = grid_index.shape
    best, bi, bj, bk = np.inf, -1, -1, -1
    c0 = int(np.rint((p[0] - origin[0]) / bin_size))
    c1 = int(np.rint((p[1] - origin[1]) / bin_size))
    c2 = int(np.rint((p[2] - origin[2]) / bin_size))
    for di in range(-1, 2):
        for dj in range(-1, 2):
            for dk in range(-1, 2):
                i, j, m = c0 + di, c1 + dj, c2 + dk
                if i < 0 or j < 0 or m < 0 or i >= sh0 or j >= sh1 or m >= sh2:
                    continue
                v = grid_index[i, j, m]
                if not v > 0:
                    continue
                dx = origin[0] + i * bin_size - p[0]
                dy = origin[1] + j * bin_size - p[1]
                dz = origin[2] + m * bin_size - p[2]
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
                key = np.round(d / bin_size, 3) * 1e4 - v / max_index
                if key < best:
                    best, bi, bj, bk = key, i, j, m
    return bi, bj, bk


@_jit
def _joint_points_into(th, links, a0, rot, shift, local, out):  # type: ignore[no-untyped-def]
    """The finger's five joint points at ``th`` ``(5, 3)`` into ``out``, through the frame
    ``(rot, shift)`` (``FingerModel.joint_points``)."""
    ca, sa = math.cos(th[0]), math.sin(th[0])
    r, h, phi = a0, 0.0, 0.0
    local[:, :] = 0.0
    local[1, 0], local[1, 1] = r * ca, r * sa
    for q in range(3):
        phi += th[q + 1]
        r += links[q] * math.cos(phi)
        h += links[q] * math.sin(phi)
        local[q + 2, 0], local[q + 2, 1], local[q + 2, 2] = r * ca, r * sa, h
    for q in range(5):
        for i in range(3):
            out[q, i] = (
                rot[i, 0] * local[q, 0]
                + rot[i, 1] * local[q, 1]
                + rot[i, 2] * local[q, 2]
                + shift[i]
            )


@_jit
def reach_rows(  # type: ignore[no-untyped-def]
    rot,
    shift,
    points,
    origin,
    bin_size,
    grid_index,
    grid_joints,
    max_index,
    links,
    a0,
    jmin,
    jmax,
    jnom,
    steps,
    tol,
    surface_kind,
    radius,
    half_length,
    samples,
):
    """``WorkspaceModel.solve_arrays`` for points ``(N, 3)`` given in frames ``(R, t)``
    (``Hand.reach_arrays``): the point in the frame, the workspace seed (the nearest reachable
    of 27 bins by distance rounded to 1e-3 bins, ties by index), damped Newton steps
    (λ = 1e-10) within the joint ranges, the weighted index ``W³ √det(J Jᵀ)``, the joint
    points ``(N, 5, 3)`` back in the frames' parent, and — for a cylinder (``surface_kind`` 0,
    ``half_length`` inf when infinite) or a sphere (1) of ``radius`` — each reaching row's link
    clearance (``Hand._clearance``: the least signed distance of the link ``samples``, weights
    ``(S, 5)`` on the joint points; inf where not computed)."""
    n = points.shape[0]
    targets = np.empty((n, 3))
    reachable = np.zeros(n, dtype=np.bool_)
    joints = np.full((n, 4), np.nan)
    index = np.zeros(n)
    residual = np.full(n, np.inf)
    joint_points = np.zeros((n, 5, 3))
    clearance = np.full(n, np.inf)
    tip, jac, a, e, y, z, low = _newton_scratch()
    local = np.empty((5, 3))
    inner = tol * 0.1
    for k in range(n):
        p = targets[k]
        for i in range(3):
            p[i] = (
                rot[k, 0, i] * (points[k, 0] - shift[k, 0])
                + rot[k, 1, i] * (points[k, 1] - shift[k, 1])
                + rot[k, 2, i] * (points[k, 2] - shift[k, 2])
            )
        if not (np.isfinite(p[0]) and np.isfinite(p[1]) and np.isfinite(p[2])):
            continue
        bi, bj, bk = _seed_bin(p, origin, bin_size, grid_index, max_index)
        if bi < 0:
            continue
        th = joints[k]
        for q in range(4):
            th[q] = min(max(grid_joints[bi, bj, bk, q], jmin[q]), jmax[q])
        res = _newton(th, p, links, a0, jmin, jmax, steps, inner, tip, jac, a, e, y, z, low)
        residual[k] = res
        _jjt(jac, a)
        det = _det3(a)
        w = _weight(th, jmin, jmax, jnom)
        value = w * w * w * math.sqrt(max(det, 0.0))
        if not (res <= tol and value > 0):
            continue
        reachable[k] = True
        index[k] = value
        _joint_points_into(th, links, a0, rot[k], shift[k], local, joint_points[k])
        if surface_kind >= 0:
            clearance[k] = _link_clearance(
                joint_points[k], surface_kind, radius, half_length, samples
            )
    return targets, reachable, joints, index, residual, joint_points, clearance


@_jit
def _link_clearance(points, surface_kind, radius, half_length, samples):  # type: ignore[no-untyped-def]
    """The least ``signed_distance`` (``Cylinder``: 0, ``Sphere``: 1) of the link samples."""
    least = np.inf
    for i in range(samples.shape[0]):
        x, y, z = 0.0, 0.0, 0.0
        for q in range(5):
            x += samples[i, q] * points[q, 0]
            y += samples[i, q] * points[q, 1]
            z += samples[i, q] * points[q, 2]
        if surface_kind == 1:
            d = math.sqrt(x * x + y * y + z * z) - radius
        else:
            d = math.sqrt(x * x + y * y) - radius  # hypot to round-off (no overflow here)
            if half_length < np.inf:
                axial = abs(z) - half_length
                outside = math.hypot(max(d, 0.0), max(axial, 0.0))
                d = outside + min(max(d, axial), 0.0)
        least = min(least, d)
    return least


@_jit
def compliance_errors(  # type: ignore[no-untyped-def]
    frame_rot,
    mount_rot,
    joints,
    links,
    a0,
    jmin,
    jmax,
    jnom,
    reach,
    contact,
    unit,
    wrenches,
    requirements,
    rank_tolerance,
    distance,
):
    """``conditioning.compliance_errors`` (with ``capacity_arrays``) for ``F`` hand frames
    ``(F, 3, 3)`` and ``S`` finger slots: slot ``s`` (mount rotation, kinematics, joints
    ``joints[f, s]``) acts at contact ``contact[s]``. Each of that contact's columns is scaled
    by ``W / reach`` times the velocity-ellipsoid radius along it, from the eigen-decomposition
    of ``J Jᵀ`` in the object frame (eigenvalues floored at 1e-16); then the task error of each
    frame's system: the distance error with ``distance``, else the paper's (``task.task_errors``:
    its left singular vectors above the rank tolerance)."""
    nf, ns = frame_rot.shape[0], mount_rot.shape[0]
    k, _, m = wrenches.shape
    out = np.empty(nf)
    rot = np.empty((3, 3))
    tip = np.empty(3)
    jac = np.empty((3, 4))
    jj = np.empty((3, 3))
    w_mat = np.empty((6, k * m))
    radius = np.empty(m)
    for f in range(nf):
        for c in range(k):
            for i in range(6):
                for col in range(m):
                    w_mat[i, c * m + col] = wrenches[c, i, col]
        for s in range(ns):
            for i in range(3):
                for j in range(3):
                    rot[i, j] = (
                        frame_rot[f, i, 0] * mount_rot[s, 0, j]
                        + frame_rot[f, i, 1] * mount_rot[s, 1, j]
                        + frame_rot[f, i, 2] * mount_rot[s, 2, j]
                    )
            th = joints[f, s]
            _tip_jac(th, links[s], a0[s], tip, jac)
            _jjt(jac, jj)
            factor = _weight(th, jmin[s], jmax[s], jnom[s]) / reach[s]
            c = contact[s]
            _radii(jj, rot, unit[c], radius)
            for col in range(m):
                scale = factor * radius[col]
                for i in range(6):
                    w_mat[i, c * m + col] *= scale
        if distance:
            out[f] = _distance_error(w_mat, k, m, requirements)[0]
        else:
            out[f] = _task_error(w_mat, k, m, requirements, rank_tolerance)
    return out


@_jit
def _radii(jj, rot, unit, radius):  # type: ignore[no-untyped-def]
    """The velocity-ellipsoid radius ``1 / √(f̂ᵀ A⁻¹ f̂)`` along each unit column ``unit[col]``,
    ``A = R (J Jᵀ) Rᵀ``: by Cholesky of ``J Jᵀ`` when its smallest eigenvalue is surely above
    the 1e-16 floor (λ_min ≥ 4 det / tr²), else from the floored eigen-decomposition."""
    tr = jj[0, 0] + jj[1, 1] + jj[2, 2]
    low = np.zeros((3, 3))
    if tr > 0 and 4.0 * _det3(jj) / (tr * tr) > 1e-12 and _cholesky(jj, low):
        g = np.empty(3)
        z = np.empty(3)
        for col in range(unit.shape[0]):
            # g = Rᵀ f̂ in the finger's frame; f̂ᵀ A⁻¹ f̂ = |L⁻¹ g|².
            f = unit[col]
            for i in range(3):
                g[i] = rot[0, i] * f[0] + rot[1, i] * f[1] + rot[2, i] * f[2]
            _forward(low, g, z)
            radius[col] = 1.0 / math.sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])
        return
    lam, vec = np.linalg.eigh(rot @ jj @ rot.T)
    for col in range(unit.shape[0]):
        acc = 0.0
        for q in range(3):
            pr = unit[col, 0] * vec[0, q] + unit[col, 1] * vec[1, q] + unit[col, 2] * vec[2, q]
            acc += pr * pr / max(lam[q], 1e-16)
        radius[col] = 1.0 / math.sqrt(acc)


@_jit
def _gram_singular(w_mat):  # type: ignore[no-untyped-def]
    """Left singular vectors and values of ``W`` ``(6, n)``, largest first, from the
    eigen-decomposition of ``W Wᵀ`` — when it is well set: ``W`` well conditioned
    (σ_min / σ_max > 0.1: the rank is surely full and the vectors' round-off is at most
    σ_max / (σ_i + σ_j) ≤ 5 times the SVD's own) and its singular values apart (eigenvalue gaps
    > 1e-6 λ_max); ``ok`` False otherwise. Where singular values coincide the basis within
    their span is LAPACK's choice, and the task error depends on it."""
    n = w_mat.shape[1]
    u = np.empty((6, 6))
    sv = np.empty(6)
    if n < 6:
        return False, u, sv
    gram = np.empty((6, 6))
    for i in range(6):
        for j in range(i, 6):
            acc = 0.0
            for c in range(n):
                acc += w_mat[i, c] * w_mat[j, c]
            gram[i, j] = acc
            gram[j, i] = acc
    lam, vec = np.linalg.eigh(gram)  # ascending
    separated = True
    for b in range(5):
        separated = separated and lam[b + 1] - lam[b] > 1e-6 * lam[5]
    if not (lam[0] > 1e-2 * lam[5] and separated):
        return False, u, sv
    for b in range(6):
        sv[b] = math.sqrt(lam[5 - b])
        for i in range(6):
            u[i, b] = vec[i, 5 - b]
    return True, u, sv


@_jit
def _left_singular(w_mat):  # type: ignore[no-untyped-def]
    """Left singular vectors and values of ``W``: :func:`_gram_singular` when it is well set,
    else the SVD (that case must take the same SVD as the numpy code)."""
    ok, u, sv = _gram_singular(w_mat)
    if ok:
        return u, sv
    u, sv, _ = np.linalg.svd(w_mat, full_matrices=False)
    return u, sv


@_jit
def task_evaluation_well_set(w, requirements, rank_tolerance):  # type: ignore[no-untyped-def]
    """``task.evaluate_task`` of wrenches ``(k, 6, m)`` — error, rank and each requirement's
    ``|E(T)|²`` — when their span's basis is well set, else a NaN error (the caller takes the
    numpy definition): the Gram path when :func:`_gram_singular` allows it, else the SVD when
    the kept singular values are apart by more than 1e-6 σ_max, as the Gram path's eigenvalues
    (each kept vector then agrees with numpy's to round-off over the gap, ≤ ~1e-10, up to a
    sign the error ignores)."""
    k, _, m = w.shape
    norms = np.zeros(requirements.shape[0])
    w_mat = np.empty((6, k * m))
    for c in range(k):
        for i in range(6):
            for col in range(m):
                w_mat[i, c * m + col] = w[c, i, col]
    ok, u, sv = _gram_singular(w_mat)
    if not ok:
        u, sv, _ = np.linalg.svd(w_mat, full_matrices=False)
        if sv.shape[0] == 0 or not sv[0] > 0:
            return np.nan, 0, norms
        for b in range(sv.shape[0] - 1):
            if sv[b + 1] > rank_tolerance * sv[0] and sv[b] - sv[b + 1] <= 1e-6 * sv[0]:
                return np.nan, 0, norms
    rank = 0
    for b in range(sv.shape[0]):
        if sv[b] > rank_tolerance * sv[0]:
            rank += 1
    error = _error_in_basis(u, sv, w_mat, k, m, requirements, rank_tolerance, norms)
    return error, rank, norms


@_jit
def task_error_well_set(w, requirements, rank_tolerance):  # type: ignore[no-untyped-def]
    """:func:`task_evaluation_well_set`'s error alone (NaN: the numpy definition decides)."""
    error, _, _ = task_evaluation_well_set(w, requirements, rank_tolerance)
    return error


@_jit
def _task_error(w_mat, k, m, requirements, rank_tolerance):  # type: ignore[no-untyped-def]
    """``task.task_errors`` of one system ``W`` ``(6, k·m)``: ``Σ_T |E(T)|²`` over its left
    singular vectors above the rank tolerance."""
    u, sv = _left_singular(w_mat)
    return _error_in_basis(u, sv, w_mat, k, m, requirements, rank_tolerance, np.empty(0))


@_jit
def _error_in_basis(u, sv, w_mat, k, m, requirements, rank_tolerance, norms):  # type: ignore[no-untyped-def]
    """``Σ_T |E(T)|²`` in the left singular basis ``u``, ``sv`` of ``W``; each ``|E(T)|²`` into
    ``norms`` when it has a place for every requirement."""
    r = sv.shape[0]
    keep = np.zeros(r, dtype=np.bool_)
    for b in range(r):
        keep[b] = sv[b] > rank_tolerance * sv[0] and sv[0] > 0
    # Capability along ± each basis vector: Σ_contacts max(0, max_columns ± b · w).
    proj = np.zeros((r, k * m))
    for b in range(r):
        for col in range(k * m):
            acc = 0.0
            for i in range(6):
                acc += u[i, b] * w_mat[i, col]
            proj[b, col] = acc
    cap_pos = np.zeros(r)
    cap_neg = np.zeros(r)
    for b in range(r):
        for c in range(k):
            hi, lo = -np.inf, np.inf
            for col in range(m):
                x = proj[b, c * m + col]
                hi, lo = max(hi, x), min(lo, x)
            cap_pos[b] += max(hi, 0.0)
            cap_neg[b] += max(-lo, 0.0)
    total = 0.0
    res = np.empty(6)
    for t in range(requirements.shape[0]):
        for i in range(6):
            res[i] = requirements[t, i]
        for b in range(r):
            if not keep[b]:
                continue
            along = 0.0
            for i in range(6):
                along += requirements[t, i] * u[i, b]
            if along == 0:
                continue
            sign = 1.0 if along > 0 else -1.0
            mag = min(cap_pos[b] if along > 0 else cap_neg[b], abs(along))
            for i in range(6):
                res[i] -= sign * mag * u[i, b]
        norm = 0.0
        for i in range(6):
            square = res[i] * res[i]
            total += square  # summed in this order as before the norms were kept
            norm += square
        if norms.shape[0] > t:
            norms[t] = norm
    return total


@_jit
def error_gradient(w, dwu, dwv, free, requirements, rank_tolerance):  # type: ignore[no-untyped-def]
    """``conditioning.error_gradient``: ``∂error/∂(u_i, v_i)`` ``(k, 2)`` of contact wrenches
    ``w`` ``(k, 6, m)`` through their derivative wrenches, for the contacts ``free`` (indices).
    The basis is the full left SVD of ``W`` and its vectors follow first-order perturbation;
    each capability moves through its direction (the active columns' sum) and through the
    moving contact's own active column; ``min(cap, |T·b|)`` takes the smaller side's
    derivative."""
    k, _, m = w.shape
    nreq = requirements.shape[0]
    grad = np.zeros((k, 2))
    if k == 0 or nreq == 0 or free.shape[0] == 0:
        return grad
    a = np.empty((6, k * m))
    for c in range(k):
        for i in range(6):
            for col in range(m):
                a[i, c * m + col] = w[c, i, col]
    u, sv, _ = np.linalg.svd(a, full_matrices=True)
    if sv.shape[0] == 0 or not sv[0] > 0:
        return grad
    lam, basis, lam_kept = _kept_basis(u, sv, rank_tolerance)
    r = basis.shape[1]
    proj = np.zeros((nreq, r))
    for t in range(nreq):
        for b in range(r):
            acc = 0.0
            for i in range(6):
                acc += requirements[t, i] * basis[i, b]
            proj[t, b] = acc
    sgn = np.sign(proj)
    kstar, best, cap, subgrad = _capabilities(w, basis, sgn)
    mag = np.minimum(cap, np.abs(proj))
    resid = np.empty((nreq, 6))
    for t in range(nreq):
        for i in range(6):
            acc = requirements[t, i]
            for b in range(r):
                acc -= sgn[t, b] * mag[t, b] * basis[i, b]
            resid[t, i] = acc
    db = np.empty((6, r))
    dmag = np.empty((nreq, r))
    for f in range(free.shape[0]):
        c = free[f]
        for q in range(2):
            d = dwu[c] if q == 0 else dwv[c]
            _basis_derivative(d, w[c], u, lam, basis, lam_kept, db)
            for t in range(nreq):
                for b in range(r):
                    if cap[t, b] < abs(proj[t, b]):
                        # d cap: the direction turns (the subgradient), and the contact's own
                        # active column moves.
                        acc = 0.0
                        for i in range(6):
                            acc += subgrad[t, b, i] * db[i, b]
                        acc *= sgn[t, b]
                        if best[t, b, c] > 0:
                            for i in range(6):
                                acc += sgn[t, b] * basis[i, b] * d[i, kstar[t, b, c]]
                    else:
                        acc = 0.0
                        for i in range(6):
                            acc += requirements[t, i] * db[i, b]
                        acc *= sgn[t, b]
                    dmag[t, b] = acc
            total = 0.0
            for t in range(nreq):
                for i in range(6):
                    dres = 0.0
                    for b in range(r):
                        dres -= sgn[t, b] * (dmag[t, b] * basis[i, b] + mag[t, b] * db[i, b])
                    total += dres * resid[t, i]
            grad[c, q] = 2.0 * total
    return grad


@_jit
def _kept_basis(u, sv, rank_tolerance):  # type: ignore[no-untyped-def]
    """The squared singular values ``(6,)`` (0 past the rank), the kept left singular vectors
    ``(6, r)`` (as ``wrench_basis``) and their squared singular values ``(r,)``."""
    lam = np.zeros(6)
    keep = np.zeros(6, dtype=np.bool_)
    for b in range(sv.shape[0]):
        lam[b] = sv[b] * sv[b]
        keep[b] = sv[b] > rank_tolerance * sv[0]
    r = 0
    for b in range(6):
        if keep[b]:
            r += 1
    basis = np.empty((6, r))
    lam_kept = np.empty(r)
    j = 0
    for b in range(6):
        if keep[b]:
            basis[:, j] = u[:, b]
            lam_kept[j] = lam[b]
            j += 1
    return lam, basis, lam_kept


@_jit
def _capabilities(w, basis, sgn):  # type: ignore[no-untyped-def]
    """Each contact's best column along each signed basis direction ``(R, r, k)``, its
    projection, the capabilities ``(R, r)`` (the positive projections' sum) and their
    subgradients ``(R, r, 6)`` (the active columns' sum)."""
    k, _, m = w.shape
    nreq, r = sgn.shape
    # Each column along each basis vector; a sign ±1 negates the sum exactly.
    along = np.zeros((r, k, m))
    for b in range(r):
        for c in range(k):
            for col in range(m):
                acc = 0.0
                for i in range(6):
                    acc += basis[i, b] * w[c, i, col]
                along[b, c, col] = acc
    kstar = np.zeros((nreq, r, k), dtype=np.intp)
    best = np.zeros((nreq, r, k))
    cap = np.zeros((nreq, r))
    subgrad = np.zeros((nreq, r, 6))
    for t in range(nreq):
        for b in range(r):
            s_tb = sgn[t, b]
            for c in range(k):
                top = -np.inf
                arg = 0
                for col in range(m):
                    x = s_tb * along[b, c, col] if s_tb != 0 else 0.0
                    if x > top:
                        top, arg = x, col
                kstar[t, b, c] = arg
                best[t, b, c] = top
                if top > 0:
                    cap[t, b] += top
                    for i in range(6):
                        subgrad[t, b, i] += w[c, i, arg]
    return kstar, best, cap, subgrad


@_jit
def _basis_derivative(d, wc, u, lam, basis, lam_kept, db):  # type: ignore[no-untyped-def]
    """``db`` ``(6, r)``: the kept basis vectors' first-order change as one contact's columns
    ``wc`` ``(6, m)`` move by ``d``: ``dG = D Wcᵀ + Wc Dᵀ``, ``u_jᵀ dG u_i`` over
    ``(λ_i − λ_j)``, then ``db = u · coef``."""
    m = wc.shape[1]
    r = basis.shape[1]
    dg = np.empty((6, 6))
    for i in range(6):
        for jj in range(6):
            acc = 0.0
            for col in range(m):
                acc += d[i, col] * wc[jj, col]
            dg[i, jj] = acc
    for i in range(6):
        for jj in range(i, 6):
            s = dg[i, jj] + dg[jj, i]
            dg[i, jj] = s
            dg[jj, i] = s
    dgb = np.empty((6, r))
    m_ = np.empty((6, r))
    _product_into(dg, basis, dgb)
    for jj in range(6):
        for b in range(r):
            denom = lam_kept[b] - lam[jj]
            if abs(denom) > 1e-12 * lam[0]:
                acc = 0.0
                for i in range(6):
                    acc += u[i, jj] * dgb[i, b]
                m_[jj, b] = acc / denom
            else:
                m_[jj, b] = 0.0
    _product_into(u, m_, db)


@_jit
def _index(th, links, a0, jmin, jmax, jnom, tip, jac, a):  # type: ignore[no-untyped-def]
    """``W³ √det(J Jᵀ)`` at ``th`` (``tip``, ``jac``, ``a`` are scratch)."""
    _tip_jac(th, links, a0, tip, jac)
    _jjt(jac, a)
    w = _weight(th, jmin, jmax, jnom)
    return w * w * w * math.sqrt(max(_det3(a), 0.0))


@_jit
def _follow_scratch():  # type: ignore[no-untyped-def]
    """Scratch for :func:`_follow_row`: :func:`_newton_scratch`'s, the rates, the gradient and
    a shifted posture (4,), and a tip (3,), Jacobian (3, 4) and J Jᵀ (3, 3) at it."""
    tip, jac, a, e, y, z, low = _newton_scratch()
    return (
        (tip, jac, a, e, y, z, low),
        (np.empty(4), np.empty(4), np.empty(4), np.empty(3), np.empty((3, 4)), np.empty((3, 3))),
    )


@_jit
def _follow_row(th, goal, links, a0, jmin, jmax, jnom, null_gain, h, flat, steps, tol, scratch):  # type: ignore[no-untyped-def]
    """One row of :func:`follow_contacts`, in place on ``th``; returns its residual and leaves
    the scratch's tip, Jacobian at the final posture."""
    (tip, jac, a, e, y, z, low), (rates, grad, shifted, s_tip, s_jac, s_a) = scratch
    _tip_jac(th, links, a0, tip, jac)
    for i in range(3):
        e[i] = goal[i] - tip[i]
    _jjt(jac, a)
    for i in range(3):
        a[i, i] += 1e-10
    _spd_solve(a, e, y, low, z)
    for q in range(4):
        rates[q] = jac[0, q] * y[0] + jac[1, q] * y[1] + jac[2, q] * y[2]
    if null_gain != 0.0:
        norm = 0.0
        for q in range(4):
            for r in range(4):
                shifted[r] = th[r]
            shifted[q] = th[q] + h
            plus = _index(shifted, links, a0, jmin, jmax, jnom, s_tip, s_jac, s_a)
            shifted[q] = th[q] - h
            minus = _index(shifted, links, a0, jmin, jmax, jnom, s_tip, s_jac, s_a)
            grad[q] = (plus - minus) / (2 * h)
            norm += grad[q] * grad[q]
        norm = math.sqrt(norm)
        if norm > flat:
            for q in range(4):
                grad[q] = null_gain * grad[q] / norm
            for i in range(3):  # J climb
                e[i] = (
                    jac[i, 0] * grad[0]
                    + jac[i, 1] * grad[1]
                    + jac[i, 2] * grad[2]
                    + jac[i, 3] * grad[3]
                )
            _spd_solve(a, e, y, low, z)  # (I − J⁺J) climb = climb − J⁺ (J climb)
            for q in range(4):
                rates[q] += grad[q] - (jac[0, q] * y[0] + jac[1, q] * y[1] + jac[2, q] * y[2])
    for q in range(4):
        th[q] = min(max(th[q] + rates[q], jmin[q]), jmax[q])
    return _newton(th, goal, links, a0, jmin, jmax, steps, tol, tip, jac, a, e, y, z, low)


@_jit
def follow_contacts(  # type: ignore[no-untyped-def]
    thetas, goals, links, a0, jmin, jmax, jnom, null_gain, h, flat, steps, tol
):
    """``displacement.follow_contacts`` row by row: damped least-squares rates toward the goal
    (λ = 1e-10) plus, with ``null_gain``, the null-space climb along the central-difference
    gradient (step ``h``; none when its norm is at most ``flat``) of ``W³ √det(J Jᵀ)``,
    clipped to the joint ranges; then Newton steps onto the goal until within ``tol``
    (``FingerModel.refine_many``). Joints ``(N, 4)`` and residuals ``(N,)``."""
    n = thetas.shape[0]
    out = np.empty((n, 4))
    residual = np.empty(n)
    scratch = _follow_scratch()
    for k in range(n):
        th = out[k]
        for q in range(4):
            th[q] = thetas[k, q]
        residual[k] = _follow_row(
            th, goals[k], links, a0, jmin, jmax, jnom, null_gain, h, flat, steps, tol, scratch
        )
    return out, residual


@_jit
def hand_step(  # type: ignore[no-untyped-def]
    r_h,
    t_h,
    mount_rot,
    mount_shift,
    tips,
    thetas,
    links,
    a0,
    jmin,
    jmax,
    jnom,
    null_gain,
    h,
    flat,
    steps,
    tol,
    limit_tol,
):
    """``displacement.hand_step`` finger by finger (each of its own kinematics): the tip
    ``tips[k]`` (object frame) into the finger's base frame ``T_O_H @ mount``, one
    :func:`follow_contacts` row onto it, then at the new posture whether it is within its
    ranges (by ``limit_tol``), its joint-limit weight ``W``, its weighted index ``W³ √det(J
    Jᵀ)`` and its five joint points in the object frame. Joints ``(S, 4)``, residuals,
    within (1.0/0.0), weights, indices ``(S,)`` and points ``(S, 5, 3)``."""
    n = thetas.shape[0]
    joints = np.empty((n, 4))
    residual = np.empty(n)
    within = np.empty(n)
    weight = np.empty(n)
    index = np.empty(n)
    points = np.empty((n, 5, 3))
    rot = np.empty((3, 3))
    shift = np.empty(3)
    goal = np.empty(3)
    local = np.empty((5, 3))
    scratch = _follow_scratch()
    tip, jac, a = scratch[0][0], scratch[0][1], scratch[0][2]
    for k in range(n):
        _product_into(r_h, mount_rot[k], rot)
        for i in range(3):
            shift[i] = (
                r_h[i, 0] * mount_shift[k, 0]
                + r_h[i, 1] * mount_shift[k, 1]
                + r_h[i, 2] * mount_shift[k, 2]
                + t_h[i]
            )
        for j in range(3):  # rotᵀ (tip − shift)
            goal[j] = (
                rot[0, j] * (tips[k, 0] - shift[0])
                + rot[1, j] * (tips[k, 1] - shift[1])
                + rot[2, j] * (tips[k, 2] - shift[2])
            )
        th = joints[k]
        for q in range(4):
            th[q] = thetas[k, q]
        residual[k] = _follow_row(
            th,
            goal,
            links[k],
            a0[k],
            jmin[k],
            jmax[k],
            jnom[k],
            null_gain,
            h,
            flat,
            steps,
            tol,
            scratch,
        )
        inside = True
        for q in range(4):
            if th[q] < jmin[k, q] - limit_tol or th[q] > jmax[k, q] + limit_tol:
                inside = False
        within[k] = 1.0 if inside else 0.0
        weight[k] = _weight(th, jmin[k], jmax[k], jnom[k])
        index[k] = _index(th, links[k], a0[k], jmin[k], jmax[k], jnom[k], tip, jac, a)
        _joint_points_into(th, links[k], a0[k], rot, shift, local, points[k])
    return joints, residual, within, weight, index, points


@_jit
def joint_torques(r_h, mount_rot, thetas, forces, links, a0):  # type: ignore[no-untyped-def]
    """``Hand.joint_torques`` finger by finger: ``τ = J(θ)ᵀ Rᵀ f`` with ``R = R_h @ mount``
    the finger base's rotation and ``f`` its force (object frame). ``(S, 4)``."""
    n = thetas.shape[0]
    out = np.empty((n, 4))
    tip = np.empty(3)
    jac = np.empty((3, 4))
    in_base = np.empty(3)
    rot = np.empty((3, 3))
    for k in range(n):
        _product_into(r_h, mount_rot[k], rot)
        for j in range(3):  # Rᵀ f
            in_base[j] = (
                rot[0, j] * forces[k, 0] + rot[1, j] * forces[k, 1] + rot[2, j] * forces[k, 2]
            )
        _tip_jac(thetas[k], links[k], a0[k], tip, jac)
        for q in range(4):
            out[k, q] = jac[0, q] * in_base[0] + jac[1, q] * in_base[1] + jac[2, q] * in_base[2]
    return out


@_jit
def _columns(n, t1, t2, friction, j, f):  # type: ignore[no-untyped-def]
    """Force column ``j`` of the point contact model into ``f``: ``n, n ± μ t1, n ± μ t2``
    (``PointContactWithFriction._combine``; column 0 alone is the frictionless contact)."""
    for i in range(3):
        if j == 0:
            f[i] = n[i]
        elif j == 1:
            f[i] = n[i] + friction * t1[i]
        elif j == 2:
            f[i] = n[i] - friction * t1[i]
        elif j == 3:
            f[i] = n[i] + friction * t2[i]
        else:
            f[i] = n[i] - friction * t2[i]


@_jit
def _torque(arm, f, out, c, j, rho):  # type: ignore[no-untyped-def]
    out[c, 3, j] = (arm[1] * f[2] - arm[2] * f[1]) / rho
    out[c, 4, j] = (arm[2] * f[0] - arm[0] * f[2]) / rho
    out[c, 5, j] = (arm[0] * f[1] - arm[1] * f[0]) / rho


@_jit
def _site_frame(kind, radius, u, v, fr):  # type: ignore[no-untyped-def]
    """``Cylinder.frame`` (``kind`` 0) or ``Sphere.frame`` (1) of one site into ``fr``
    ``(12, 3)``: p, n, t1, t2 and their u and v derivatives, in ``SurfaceFrame``'s order."""
    cu, su = math.cos(u), math.sin(u)
    fr[:, :] = 0.0
    if kind == 0:
        fr[0, 0], fr[0, 1], fr[0, 2] = radius * cu, radius * su, v
        fr[1, 0], fr[1, 1] = -cu, -su
        fr[2, 0], fr[2, 1] = -su, cu
        fr[3, 2] = 1.0
        fr[4, 0], fr[4, 1] = -radius * su, radius * cu
        fr[5, 2] = 1.0
        fr[6, 0], fr[6, 1] = su, -cu
        fr[8, 0], fr[8, 1] = -cu, -su
        return
    cv, sv = math.cos(v), math.sin(v)
    x, y = cv * cu, cv * su
    xu, yu = -cv * su, cv * cu
    xv, yv = -sv * cu, -sv * su
    fr[0, 0], fr[0, 1], fr[0, 2] = radius * x, radius * y, radius * sv
    fr[1, 0], fr[1, 1], fr[1, 2] = -x, -y, -sv
    fr[2, 0], fr[2, 1] = -su, cu
    fr[3, 0], fr[3, 1], fr[3, 2] = xv, yv, cv
    fr[4, 0], fr[4, 1] = radius * xu, radius * yu
    fr[5, 0], fr[5, 1], fr[5, 2] = radius * xv, radius * yv, radius * cv
    fr[6, 0], fr[6, 1] = -xu, -yu
    fr[7, 0], fr[7, 1], fr[7, 2] = -xv, -yv, -cv
    fr[8, 0], fr[8, 1] = -cu, -su
    fr[10, 0], fr[10, 1] = sv * su, -sv * cu
    fr[11, 0], fr[11, 1], fr[11, 2] = -x, -y, -sv


@_jit
def surface_wrench_systems(  # type: ignore[no-untyped-def]
    kind, radius, u, v, friction, columns, rho, center, derivatives
):
    """``contact.contact_wrenches`` ``(k, 6, m)`` of sites ``(u, v)`` on a cylinder about z
    (``kind`` 0: ``Cylinder.frame``) or a sphere (1: ``Sphere.frame``) of ``radius``, for the
    point contact with friction (``columns`` 5) or without (1); torques ``(p − c) × f / ρ``.
    With ``derivatives``, also ``contact.contact_wrench_derivatives`` ``∂w/∂u``, ``∂w/∂v``
    (else two empty arrays)."""
    k = u.shape[0]
    out = np.empty((k, 6, columns))
    kd = k if derivatives else 0
    out_u = np.empty((kd, 6, columns))
    out_v = np.empty((kd, 6, columns))
    fr = np.zeros((12, 3))  # p, n, t1, t2 and their u, v derivatives, as SurfaceFrame
    p, n, t1, t2, p_u, p_v, n_u, n_v = fr[0], fr[1], fr[2], fr[3], fr[4], fr[5], fr[6], fr[7]
    t1_u, t1_v, t2_u, t2_v = fr[8], fr[9], fr[10], fr[11]
    arm = np.empty(3)
    f = np.empty(3)
    fd = np.empty(3)
    tq = np.empty(3)
    for c in range(k):
        _site_frame(kind, radius, u[c], v[c], fr)
        for i in range(3):
            arm[i] = p[i] - center[i]
        for j in range(columns):
            _columns(n, t1, t2, friction, j, f)
            for i in range(3):
                out[c, i, j] = f[i]
            _torque(arm, f, out, c, j, rho)
            if not derivatives:
                continue
            # ∂w/∂q = [∂f/∂q ; (∂p/∂q × f + (p − c) × ∂f/∂q) / ρ]
            for dq in range(2):
                pd = p_u if dq == 0 else p_v
                if dq == 0:
                    _columns(n_u, t1_u, t2_u, friction, j, fd)
                else:
                    _columns(n_v, t1_v, t2_v, friction, j, fd)
                dst = out_u if dq == 0 else out_v
                tq[0] = pd[1] * f[2] - pd[2] * f[1]
                tq[1] = pd[2] * f[0] - pd[0] * f[2]
                tq[2] = pd[0] * f[1] - pd[1] * f[0]
                for i in range(3):
                    dst[c, i, j] = fd[i]
                dst[c, 3, j] = (tq[0] + (arm[1] * fd[2] - arm[2] * fd[1])) / rho
                dst[c, 4, j] = (tq[1] + (arm[2] * fd[0] - arm[0] * fd[2])) / rho
                dst[c, 5, j] = (tq[2] + (arm[0] * fd[1] - arm[1] * fd[0])) / rho
    return out, out_u, out_v


@_jit
def surface_task_evaluation(  # type: ignore[no-untyped-def]
    kind, radius, u, v, friction, columns, rho, center, requirements, rank_tolerance
):
    """:func:`task_evaluation_well_set` of :func:`surface_wrench_systems`' wrenches."""
    w, _, _ = surface_wrench_systems(kind, radius, u, v, friction, columns, rho, center, False)
    return task_evaluation_well_set(w, requirements, rank_tolerance)


@_jit
def surface_sites(kind, radius, u, v):  # type: ignore[no-untyped-def]
    """The points ``p``, inward normals ``n`` ``(k, 3)`` and ``|∂p/∂u|``, ``|∂p/∂v|`` ``(k, 2)``
    of sites ``(u, v)`` (:func:`_site_frame`), as ``np.linalg.norm`` gives the last two."""
    k = u.shape[0]
    p = np.empty((k, 3))
    n = np.empty((k, 3))
    metric = np.empty((k, 2))
    fr = np.zeros((12, 3))
    for c in range(k):
        _site_frame(kind, radius, u[c], v[c], fr)
        for i in range(3):
            p[c, i], n[c, i] = fr[0, i], fr[1, i]
        for j in range(2):
            d = fr[4 + j]
            metric[c, j] = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    return p, n, metric


_closest_point = _with_helpers(nearest.closest_point, nearest.HELPERS)


@_jit
def closest_points(w_mat, k, m, requirements):  # type: ignore[no-untyped-def]
    """``wrench_set.closest_points``: each requirement's squared distance to the wrench set of
    ``W`` ``(6, k·m)``, its closest point ``(R, 6)`` and column weights ``(R, k·m)``."""
    n_req = requirements.shape[0]
    d2 = np.zeros(n_req)
    points = np.zeros((n_req, 6))
    weights = np.zeros((n_req, k * m))
    for t in range(n_req):
        d2[t] = _closest_point(w_mat, k, m, requirements[t], weights[t], points[t])
    return d2, points, weights


@_jit
def _distance_error(w_mat, k, m, requirements):  # type: ignore[no-untyped-def]
    """``Σ_T |T − Π_C(T)|²`` of ``W`` ``(6, k·m)`` and the tie-break
    ``Σ_T max(|T − Π_C(T)| − MET, 0)``, summed in requirement order."""
    weights = np.zeros(k * m)
    point = np.zeros(6)
    total = 0.0
    spread = 0.0
    for t in range(requirements.shape[0]):
        d2 = _closest_point(w_mat, k, m, requirements[t], weights, point)
        total += d2
        spread += max(math.sqrt(d2) - MET, 0.0)
    return total, spread


@_jit
def _flat(w):  # type: ignore[no-untyped-def]
    k, _, m = w.shape
    w_mat = np.empty((6, k * m))
    for c in range(k):
        for i in range(6):
            for col in range(m):
                w_mat[i, c * m + col] = w[c, i, col]
    return w_mat


@_jit
def _rank(w_mat, rank_tolerance):  # type: ignore[no-untyped-def]
    """The number of singular values of ``W`` above ``rank_tolerance`` times the largest."""
    if w_mat.shape[1] == 0:
        return 0
    sv = np.linalg.svd(w_mat, full_matrices=False)[1]
    if not sv[0] > 0:
        return 0
    rank = 0
    for b in range(sv.shape[0]):
        if sv[b] > rank_tolerance * sv[0]:
            rank += 1
    return rank


@_jit
def distance_evaluation(w, requirements, rank_tolerance):  # type: ignore[no-untyped-def]
    """The distance error of wrenches ``(k, 6, m)``, the rank of their span and each
    requirement's ``|T − Π_C(T)|²``."""
    k, _, m = w.shape
    w_mat = _flat(w)
    d2, _, _ = closest_points(w_mat, k, m, requirements)
    total = 0.0
    for t in range(d2.shape[0]):
        total += d2[t]
    return total, _rank(w_mat, rank_tolerance), d2


@_jit
def surface_distance_evaluation(  # type: ignore[no-untyped-def]
    kind, radius, u, v, friction, columns, rho, center, requirements, rank_tolerance
):
    """:func:`distance_evaluation` of :func:`surface_wrench_systems`' wrenches."""
    w, _, _ = surface_wrench_systems(kind, radius, u, v, friction, columns, rho, center, False)
    return distance_evaluation(w, requirements, rank_tolerance)


@_jit
def surface_distance_error(  # type: ignore[no-untyped-def]
    kind, radius, u, v, friction, columns, rho, center, requirements
):
    """The distance error and its tie-break of the sites' wrenches (a line-search
    candidate's)."""
    w, _, _ = surface_wrench_systems(kind, radius, u, v, friction, columns, rho, center, False)
    k, _, m = w.shape
    return _distance_error(_flat(w), k, m, requirements)


@_jit
def distance_gradient(w, dwu, dwv, free, requirements, spread):  # type: ignore[no-untyped-def]
    """``wrench_set.distance_gradient`` of the closest points of wrenches ``(k, 6, m)``:
    ``−2 Σ_T (T − W λ*_T) · (∂W_c/∂q) λ*_T`` for the free contacts ``c``, ``(k, 2)``; with
    ``spread`` the tie-break's, each requirement's term divided by ``2 |T − W λ*_T|`` (0 where
    it is met: within ``MET``)."""
    k, _, m = w.shape
    w_mat = _flat(w)
    grad = np.zeros((k, 2))
    weights = np.zeros(k * m)
    point = np.zeros(6)
    res = np.zeros(6)
    for t in range(requirements.shape[0]):
        d2 = _closest_point(w_mat, k, m, requirements[t], weights, point)
        coef = -2.0
        if spread:
            coef = -1.0 / math.sqrt(d2) if d2 > MET * MET else 0.0
        for i in range(6):
            res[i] = requirements[t, i] - point[i]
        for f in range(free.shape[0]):
            c = free[f]
            for q in range(2):
                dw = dwu if q == 0 else dwv
                acc = 0.0
                for col in range(m):
                    lam = weights[c * m + col]
                    if lam == 0.0:
                        continue
                    s = 0.0
                    for i in range(6):
                        s += res[i] * dw[c, i, col]
                    acc += lam * s
                grad[c, q] += coef * acc
    return grad


@_jit
def _face_basis(w_mat, k, m, res, scale, face_tolerance, basis):  # type: ignore[no-untyped-def]
    """An orthonormal basis ``(6, n)`` of ``wrench_set.face_directions`` for residual ``res``
    in ``basis``, by Gram–Schmidt orthogonalised twice; a direction left shorter than
    ``face_tolerance · scale`` adds none. Returns ``n``."""
    rnorm = 0.0
    for i in range(6):
        rnorm += res[i] * res[i]
    tol = face_tolerance * math.sqrt(rnorm) * scale
    size = 0
    vec = np.zeros(6)
    support = np.zeros(m)
    for j in range(k):
        top = 0.0
        for col in range(m):
            s = 0.0
            for i in range(6):
                s += res[i] * w_mat[i, j * m + col]
            support[col] = s
            top = max(top, s)
        holds_zero = top <= tol
        first = -1
        for col in range(m):
            if not support[col] >= top - tol:
                continue
            if first < 0:
                first = col
                if not holds_zero:
                    continue
            dot = 0.0
            length = 0.0
            for i in range(6):
                vec[i] = w_mat[i, j * m + col]
                if not holds_zero:
                    vec[i] -= w_mat[i, j * m + first]
                dot += res[i] * vec[i]
                length += vec[i] * vec[i]
            if abs(dot) > face_tolerance * math.sqrt(rnorm) * math.sqrt(length):
                continue  # not orthogonal to the residual as a direction
            for _ in range(2):
                for b in range(size):
                    dot = 0.0
                    for i in range(6):
                        dot += basis[i, b] * vec[i]
                    for i in range(6):
                        vec[i] -= dot * basis[i, b]
            norm = 0.0
            dot = 0.0
            for i in range(6):
                norm += vec[i] * vec[i]
                dot += res[i] * vec[i]
            norm = math.sqrt(norm)
            # What is left of a nearly dependent direction is round-off: orthogonal to the
            # residual it must still be, as a direction.
            square = abs(dot) <= face_tolerance * math.sqrt(rnorm) * norm
            if norm > face_tolerance * scale and square and size < 6:
                for i in range(6):
                    basis[i, size] = vec[i] / norm
                size += 1
    return size


@_jit
def distance_jacobian(w, dwu, dwv, free, requirements, face_tolerance):  # type: ignore[no-untyped-def]
    """``wrench_set.distance_jacobian`` of the closest points of wrenches ``(k, 6, m)``: the
    residuals' face-held derivatives ``(R, 6, k, 2)`` for the free contacts, the residuals
    ``(R, 6)``, the squared distances ``(R,)`` and the error's gradient ``(k, 2)``
    (:func:`distance_gradient`'s, summed in another order)."""
    k, _, m = w.shape
    n_req = requirements.shape[0]
    w_mat = _flat(w)
    scale = 0.0
    for c in range(k * m):
        norm = 0.0
        for i in range(6):
            norm += w_mat[i, c] * w_mat[i, c]
        scale = max(scale, math.sqrt(norm))
    jac = np.zeros((n_req, 6, k, 2))
    res = np.zeros((n_req, 6))
    d2 = np.zeros(n_req)
    grad = np.zeros((k, 2))
    weights = np.zeros(k * m)
    point = np.zeros(6)
    basis = np.zeros((6, 6))
    mv = np.zeros(6)
    for t in range(n_req):
        d2[t] = _closest_point(w_mat, k, m, requirements[t], weights, point)
        for i in range(6):
            res[t, i] = requirements[t, i] - point[i]
        if not d2[t] > 0.0:
            continue
        size = _face_basis(w_mat, k, m, res[t], scale, face_tolerance, basis)
        for f in range(free.shape[0]):
            c = free[f]
            for q in range(2):
                dw = dwu if q == 0 else dwv
                along = 0.0
                for i in range(6):
                    acc = 0.0
                    for col in range(m):
                        acc += weights[c * m + col] * dw[c, i, col]
                    mv[i] = acc
                    along += res[t, i] * acc
                grad[c, q] += -2.0 * along
                for b in range(size):
                    dot = 0.0
                    for i in range(6):
                        dot += basis[i, b] * mv[i]
                    for i in range(6):
                        mv[i] -= dot * basis[i, b]
                for i in range(6):
                    jac[t, i, c, q] = -mv[i]
    return jac, res, d2, grad


@_jit
def surface_distance_jacobian(  # type: ignore[no-untyped-def]
    kind, radius, u, v, friction, columns, rho, center, free, requirements, face_tolerance
):
    """:func:`distance_jacobian` of :func:`surface_wrench_systems`' wrenches."""
    w, dwu, dwv = surface_wrench_systems(kind, radius, u, v, friction, columns, rho, center, True)
    return distance_jacobian(w, dwu, dwv, free, requirements, face_tolerance)


@_jit
def gauss_newton_solve(jac, res, d2, metric, cutoff):  # type: ignore[no-untyped-def]
    """``conditioning.gauss_newton_solve``: the Gauss–Newton step ``(k, 2)`` per metre of
    travel from the unmet requirements' normal equations' pseudo-inverse (eigenvalues at most
    ``cutoff`` times the largest dropped)."""
    n_req, _, k, _ = jac.shape
    n = 2 * k
    a = np.zeros((6 * n_req, n))
    b = np.zeros(6 * n_req)
    rows = 0
    live = np.zeros(6 * n_req, dtype=np.bool_)
    for t in range(n_req):
        if not d2[t] > 0.0:
            continue
        for i in range(6):
            for c in range(k):
                for q in range(2):
                    a[rows, 2 * c + q] = jac[t, i, c, q] / metric[c, q]
            b[rows] = -res[t, i]
            live[rows] = d2[t] > MET * MET
            rows += 1
    step = np.zeros((k, 2))
    h = np.zeros((n, n))
    g = np.zeros(n)  # the unmet requirements' Jᵀ(−r)
    for r in range(rows):
        if not live[r]:
            continue
        for x in range(n):
            g[x] += a[r, x] * b[r]
            for y in range(n):
                h[x, y] += a[r, x] * a[r, y]
    # A fixed contact's coordinates (columns of zeros) are none of the solve's.
    used = np.zeros(n, dtype=np.intp)
    size = 0
    for x in range(n):
        for r in range(rows):
            if a[r, x] != 0.0:
                used[size] = x
                size += 1
                break
    sol = np.zeros(n)
    if size > 0:
        hu = np.empty((size, size))
        for x in range(size):
            for y in range(size):
                hu[x, y] = h[used[x], used[y]]
        vals, vecs = np.linalg.eigh(hu)
        top = vals[size - 1]
        for e in range(size):
            if not (top > 0.0 and vals[e] > cutoff * top):
                continue
            proj = 0.0
            for x in range(size):
                proj += vecs[x, e] * g[used[x]]
            for x in range(size):
                sol[used[x]] += vecs[x, e] * proj / vals[e]
    for c in range(k):
        for q in range(2):
            step[c, q] = sol[2 * c + q]
    return step


@_jit
def surface_gauss_newton(  # type: ignore[no-untyped-def]
    kind,
    radius,
    u,
    v,
    friction,
    columns,
    rho,
    center,
    free,
    requirements,
    face_tolerance,
    metric,
    cutoff,
):
    """:func:`gauss_newton_solve` of :func:`surface_distance_jacobian`: the step (per metre),
    the gradient (per site coordinate) and the squared distances."""
    jac, res, d2, grad = surface_distance_jacobian(
        kind, radius, u, v, friction, columns, rho, center, free, requirements, face_tolerance
    )
    return gauss_newton_solve(jac, res, d2, metric, cutoff), grad, d2


@_jit
def walk_faces(tables, face, d, b, remaining, beyond):  # type: ignore[no-untyped-def]
    """``mesh.walk_faces``: the same operations in the same order, on the walk tables'
    arrays; ``d`` and ``b`` are worked in place. (face, ended, crossed)."""
    e1, e2, gram_inv, edge_unit, edge_out, slots, crease, neighbours = tables
    crossed = False
    entered = -1
    rate = np.empty(3)
    into = np.empty(3)
    for _ in range(4 * neighbours.shape[0] + 8):
        r1 = d[0] * e1[face, 0] + d[1] * e1[face, 1] + d[2] * e1[face, 2]
        r2 = d[0] * e2[face, 0] + d[1] * e2[face, 1] + d[2] * e2[face, 2]
        s_ = gram_inv[face, 0, 0] * r1 + gram_inv[face, 0, 1] * r2
        t_ = gram_inv[face, 1, 0] * r1 + gram_inv[face, 1, 1] * r2
        rate[0], rate[1], rate[2] = -s_ - t_, s_, t_
        s_exit, edge = math.inf, -1
        for i in range(3):
            if rate[i] < 0 and (i + 1) % 3 != entered:
                s_i = -b[i] / rate[i]
                if s_i < s_exit:
                    s_exit, edge = s_i, (i + 1) % 3
        if s_exit >= remaining:
            for i in range(3):
                b[i] = b[i] + remaining * rate[i]
            return face, True, crossed
        for i in range(3):
            b[i] = b[i] + s_exit * rate[i]
        remaining -= max(s_exit, 0.0)
        nxt = neighbours[face, edge]
        if nxt < 0:
            return face, True, crossed
        if beyond >= 0.0 and not crossed and crease[face, edge]:
            crossed = True
            remaining = min(remaining, beyond)
        slot_a, slot_b = slots[face, edge, 0], slots[face, edge, 1]
        k_next = -1
        for k in range(3):
            if (k == slot_a and (k + 1) % 3 == slot_b) or (k == slot_b and (k + 1) % 3 == slot_a):
                k_next = k
                break
        along = (
            d[0] * edge_unit[face, edge, 0]
            + d[1] * edge_unit[face, edge, 1]
            + d[2] * edge_unit[face, edge, 2]
        )
        across = (
            d[0] * edge_out[face, edge, 0]
            + d[1] * edge_out[face, edge, 1]
            + d[2] * edge_out[face, edge, 2]
        )
        for j in range(3):
            into[j] = along * edge_unit[face, edge, j] - across * edge_out[nxt, k_next, j]
        size = math.sqrt(into[0] * into[0] + into[1] * into[1] + into[2] * into[2])
        for j in range(3):
            d[j] = into[j] / size
        wa, wb = b[edge], b[(edge + 1) % 3]
        total = wa + wb
        b[0], b[1], b[2] = 0.0, 0.0, 0.0
        b[slot_a], b[slot_b] = wa / total, wb / total
        face, entered = nxt, k_next
    return face, False, crossed


@_jit
def _dot3(a, b):  # type: ignore[no-untyped-def]
    return (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]


@_jit
def _cross3(a, b, out):  # type: ignore[no-untyped-def]
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@_jit
def _combine3(c, rows, out):  # type: ignore[no-untyped-def]
    """``Σ_i c_i rows_i``, summed as numpy sums an axis of three: ``(c0 r0 + c1 r1) + c2 r2``."""
    for j in range(3):
        out[j] = (c[0] * rows[0, j] + c[1] * rows[1, j]) + c[2] * rows[2, j]


@_jit
def _mesh_bary_rate(d, e1, e2, g11, g12, g22, det, out):  # type: ignore[no-untyped-def]
    r1, r2 = _dot3(d, e1), _dot3(d, e2)
    s_ = (g22 * r1 - g12 * r2) / det
    t_ = (g11 * r2 - g12 * r1) / det
    out[0], out[1], out[2] = -s_ - t_, s_, t_


@_jit
def _mesh_dn(b_d, corners, outward, length, r, out):  # type: ignore[no-untyped-def]
    _combine3(b_d, corners, r)
    k = _dot3(r, outward)
    for j in range(3):
        out[j] = -(r[j] - k * outward[j]) / length


@_jit
def _mesh_dt(n_d, n, ref, t2, m_len, t1_d, t2_d, a, b):  # type: ignore[no-untyped-def]
    kd, kn = _dot3(ref, n_d), _dot3(ref, n)
    for j in range(3):
        a[j] = -kd * n[j] - kn * n_d[j]  # m_d
    k = _dot3(a, t2)
    for j in range(3):
        t2_d[j] = (a[j] - k * t2[j]) / m_len
    _cross3(n_d, t2, a)
    _cross3(n, t2_d, b)
    for j in range(3):
        t1_d[j] = a[j] + b[j]


@_jit
def _mesh_lift_rate(d, b_d, n_d, b, w, corners, disp, n, h, alpha, c, wd, disp_d, out):  # type: ignore[no-untyped-def]
    for i in range(3):
        wd[i] = _dot3(d, corners[i])
    for i in range(3):
        c[i] = b_d[i] * w[i] + b[i] * wd[i]
    _combine3(c, corners, disp_d)
    for j in range(3):
        disp_d[j] = -alpha * disp_d[j]
    h_d = _dot3(disp_d, n) + _dot3(disp, n_d)
    for j in range(3):
        out[j] = (d[j] + h_d * n[j]) + h * n_d[j]


@_jit
def _local_frame(  # type: ignore[no-untyped-def]
    vertices, faces, corner_normals, f, b, polar, tri, outward, n, ref, t1, t2, e1, e2, fn
):
    """The local frame at barycentric ``b`` of face ``f`` (``mesh.frames_of_rows``' first
    part): its triangle, the interpolated outward normal and the inward ``n``, the tangents'
    reference axis, ``t1``, ``t2``, the face's edges and unit normal, into the arrays given;
    the normal's length before normalising and ``t2``'s (``m``'s) length."""
    for r in range(3):
        for j in range(3):
            tri[r, j] = vertices[faces[f, r], j]
    _combine3(b, corner_normals[f], outward)
    length = math.sqrt(_dot3(outward, outward))
    for j in range(3):
        outward[j] = outward[j] / length
        n[j] = -outward[j]
    ref[0], ref[1], ref[2] = 0.0, 0.0, 1.0
    if abs(n[2]) > polar:
        ref[0], ref[2] = 1.0, 0.0
    k = _dot3(ref, n)
    for j in range(3):
        t2[j] = ref[j] - k * n[j]
    m_len = math.sqrt(_dot3(t2, t2))
    for j in range(3):
        t2[j] = t2[j] / m_len
    _cross3(n, t2, t1)
    for j in range(3):
        e1[j] = tri[1, j] - tri[0, j]
        e2[j] = tri[2, j] - tri[0, j]
    _cross3(e1, e2, fn)
    size = math.sqrt(_dot3(fn, fn))
    for j in range(3):
        fn[j] = fn[j] / size
    return length, m_len


@_jit
def mesh_frames(vertices, faces, corner_normals, face_of, bary, polar, alpha, out):  # type: ignore[no-untyped-def]
    """``mesh.frames_at`` of a mesh without fillets: each point's frame into ``out``
    ``(12, k, 3)`` (the ``SurfaceFrame`` fields in order), the same operations in the same
    order; False where a face's corner normals cancel."""
    tri = np.empty((3, 3))
    v = np.empty((9, 3))  # scratch rows
    for i in range(face_of.shape[0]):
        f = face_of[i]
        corners = corner_normals[f]
        b = bary[i]
        p, n, t1, t2 = out[0, i], out[1, i], out[2, i], out[3, i]
        outward, ref, e1, e2, fn = v[1], v[2], v[4], v[5], v[6]
        length, m_len = _local_frame(
            vertices, faces, corner_normals, f, b, polar, tri, outward, n, ref, t1, t2, e1, e2, fn
        )
        if not length > 0:
            return False
        g11, g12, g22 = _dot3(e1, e1), _dot3(e1, e2), _dot3(e2, e2)
        det = g11 * g22 - g12 * g12
        # the in-plane motions along t1 and t2, their barycentric and normal rates
        p_u, p_v = np.empty(3), np.empty(3)
        ku, kv = _dot3(t1, fn), _dot3(t2, fn)
        for j in range(3):
            p_u[j] = t1[j] - ku * fn[j]
            p_v[j] = t2[j] - kv * fn[j]
        b_u, b_v = np.empty(3), np.empty(3)
        _mesh_bary_rate(p_u, e1, e2, g11, g12, g22, det, b_u)
        _mesh_bary_rate(p_v, e1, e2, g11, g12, g22, det, b_v)
        n_u, n_v = out[6, i], out[7, i]
        _mesh_dn(b_u, corners, outward, length, v[7], n_u)
        _mesh_dn(b_v, corners, outward, length, v[7], n_v)
        _mesh_dt(n_u, n, ref, t2, m_len, out[8, i], out[10, i], v[7], v[8])
        _mesh_dt(n_v, n, ref, t2, m_len, out[9, i], out[11, i], v[7], v[8])
        # Phong's lift along n (mesh._lifted)
        _combine3(b, tri, p)
        w = np.empty(3)
        for r in range(3):
            w[r] = ((p[0] - tri[r, 0]) * corners[r, 0] + (p[1] - tri[r, 1]) * corners[r, 1]) + (
                p[2] - tri[r, 2]
            ) * corners[r, 2]
        c = np.empty(3)
        for r in range(3):
            c[r] = b[r] * w[r]
        disp = np.empty(3)
        _combine3(c, corners, disp)
        for j in range(3):
            disp[j] = -alpha * disp[j]
        h = _dot3(disp, n)
        wd, disp_d = np.empty(3), np.empty(3)
        _mesh_lift_rate(p_u, b_u, n_u, b, w, corners, disp, n, h, alpha, c, wd, disp_d, out[4, i])
        _mesh_lift_rate(p_v, b_v, n_v, b, w, corners, disp, n, h, alpha, c, wd, disp_d, out[5, i])
        for j in range(3):
            p[j] = p[j] + h * n[j]
    return True


@_jit
def walk_from(vertices, faces, corner_normals, tables, face, b, du, dv, beyond, polar):  # type: ignore[no-untyped-def]
    """``mesh.walk_from``: the step's direction in the face, then :func:`walk_faces`; ``b``
    is worked in place. (moved, face, ended, crossed)."""
    v = np.empty((8, 3))  # scratch rows
    tri, n, t1, t2, fn = np.empty((3, 3)), v[0], v[1], v[2], v[3]
    _local_frame(
        vertices, faces, corner_normals, face, b, polar, tri, v[4], n, v[5], t1, t2, v[6], v[7], fn
    )
    step = np.empty(3)
    for j in range(3):
        step[j] = du * t1[j] + dv * t2[j]
    k = _dot3(step, fn)
    d = np.empty(3)
    for j in range(3):
        d[j] = step[j] - k * fn[j]
    remaining = math.sqrt(du * du + dv * dv)
    norm = math.sqrt(_dot3(d, d))
    if remaining == 0.0 or norm == 0.0:
        return False, face, True, False
    for j in range(3):
        d[j] = d[j] / norm
    end, ended, crossed = walk_faces(tables, face, d, b, remaining, beyond)
    return True, end, ended, crossed


@_jit
def wrenches_of_forces(forces, points, torque_scale, center):  # type: ignore[no-untyped-def]
    """``contact.wrenches_of_forces`` of ``(k, m, 3)`` forces at ``(k, 3)`` points: the force
    rows, then ``(p − c) × f / ρ``, element by element as ``geometry.cross`` has it."""
    k, m = forces.shape[0], forces.shape[1]
    out = np.empty((k, 6, m))
    for i in range(k):
        a0, a1, a2 = points[i, 0] - center[0], points[i, 1] - center[1], points[i, 2] - center[2]
        for c in range(m):
            f0, f1, f2 = forces[i, c, 0], forces[i, c, 1], forces[i, c, 2]
            out[i, 0, c], out[i, 1, c], out[i, 2, c] = f0, f1, f2
            out[i, 3, c] = (a1 * f2 - a2 * f1) / torque_scale
            out[i, 4, c] = (a2 * f0 - a0 * f2) / torque_scale
            out[i, 5, c] = (a0 * f1 - a1 * f0) / torque_scale
    return out


def warm() -> None:
    """Compile (or load from the disk cache) every kernel: each called once on small inputs."""
    k = sys.modules[__name__]
    eye = np.eye(3)[None]
    grid = np.ones((3, 3, 3))
    posture = np.array([0.0, 0.6, 0.9, 0.8])
    limits = (np.full(4, -2.0), np.full(4, 2.0), np.zeros(4))
    k.reach_rows(
        eye, np.zeros((1, 3)), np.full((1, 3), 0.05), np.zeros(3), 0.01, grid,
        np.broadcast_to(posture, (3, 3, 3, 4)).copy(), 1.0, np.full(3, 0.04), 0.01,
        *limits, 8, 1e-6, 0, 0.05, np.inf, np.ones((2, 5)) / 5,
    )  # fmt: skip
    k.compliance_errors(
        eye, eye, posture[None, None], np.full((1, 3), 0.04), np.full(1, 0.01),
        limits[0][None], limits[1][None], limits[2][None], np.ones(1), np.zeros(1, np.intp),
        np.tile(np.eye(3)[None, :2], (1, 1, 1)), np.ones((1, 6, 2)), np.eye(6), 1e-9, True,
    )  # fmt: skip
    w = np.ones((1, 6, 2))
    k.error_gradient(w, w, w, np.zeros(1, np.intp), np.eye(6), 1e-9)
    k.task_error_well_set(np.ones((1, 6, 2)), np.eye(6), 1e-9)
    k.distance_gradient(w, w, w, np.zeros(1, np.intp), np.eye(6), True)
    k.distance_jacobian(w, w, w, np.zeros(1, np.intp), np.eye(6), 1e-9)
    k.closest_points(np.ones((6, 2)), 1, 2, np.eye(6))
    dh = np.ones(6)
    k.reach_margins(eye, np.ones((1, 3)), dh, dh, dh, np.ones((6, 2)), np.zeros(1))
    k.distance_evaluation(w, np.eye(6), 1e-9)
    site = np.zeros(1)
    k.surface_distance_evaluation(0, 0.05, site, site, 0.5, 5, 0.05, np.zeros(3), np.eye(6), 1e-9)
    k.surface_distance_error(0, 0.05, site, site, 0.5, 5, 0.05, np.zeros(3), np.eye(6))
    free = np.zeros(1, np.intp)
    k.surface_distance_jacobian(
        0, 0.05, site, site, 0.5, 5, 0.05, np.zeros(3), free, np.eye(6), 1e-9
    )
    k.surface_gauss_newton(
        0, 0.05, site, site, 0.5, 5, 0.05, np.zeros(3), free, np.eye(6), 1e-9,
        np.ones((1, 2)), 1e-12,
    )  # fmt: skip
    k.gauss_newton_solve(np.ones((6, 6, 1, 2)), np.ones((6, 6)), np.ones(6), np.ones((1, 2)), 1e-12)
    k.surface_task_evaluation(0, 0.05, site, site, 0.5, 5, 0.05, np.zeros(3), np.eye(6), 1e-9)
    k.surface_wrench_systems(1, 0.05, site, site, 0.5, 5, 0.05, np.zeros(3), True)
    k.surface_sites(0, 0.05, site, site)
    k.mesh_frames(
        np.eye(3), np.array([[0, 1, 2]], np.int64), np.ones((1, 3, 3)), np.zeros(1, np.int64),
        np.full((1, 3), 1 / 3), 0.9, 0.5, np.empty((12, 1, 3)),
    )  # fmt: skip
    k.wrenches_of_forces(np.ones((1, 5, 3)), np.ones((1, 3)), 0.05, np.zeros(3))
    e = np.eye(3)[None]
    tables = (
        e[:, 0], e[:, 1], np.eye(2)[None], np.tile(e, (1, 1, 1)), np.tile(e, (1, 1, 1)),
        np.zeros((1, 3, 2), np.int64), np.zeros((1, 3), np.bool_), np.full((1, 3), -1, np.int64),
    )  # fmt: skip
    corner = np.ones((1, 3, 3))
    triangle = (np.eye(3), np.array([[0, 1, 2]], np.int64), corner)
    k.walk_from(*triangle, tables, 0, np.full(3, 1 / 3), 0.01, 0.0, -1.0, 0.9)
    k.walk_faces(tables, 0, np.array([1.0, 0.0, 0.0]), np.full(3, 1 / 3), 1.0, -1.0)
    k.follow_contacts(
        posture[None].copy(), np.full((1, 3), 0.05), np.full(3, 0.04), 0.01, *limits,
        0.01, 1e-6, 1e-12, 12, 1e-8,
    )  # fmt: skip
    k.hand_step(
        np.eye(3), np.zeros(3), eye, np.zeros((1, 3)), np.full((1, 3), 0.05), posture[None].copy(),
        np.full((1, 3), 0.04), np.full(1, 0.01), limits[0][None], limits[1][None],
        limits[2][None], 0.01, 1e-6, 1e-12, 12, 1e-8, 1e-9,
    )  # fmt: skip
    k.joint_torques(
        np.eye(3),
        eye,
        posture[None].copy(),
        np.ones((1, 3)),
        np.full((1, 3), 0.04),
        np.full(1, 0.01),
    )
