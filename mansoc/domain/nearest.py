"""The closest point of the contacts' wrench set to a wrench: Wolfe's nearest-point algorithm.

The wrench set ``C = Σ_j conv{0, w_j1, …, w_jm}`` (docs/conventions.md, Task error) is a
polytope whose vertices pick, for every contact, either no force or one of its columns; its
support map in a direction ``d`` is such a vertex, found contact by contact. The closest point
of ``C`` to ``T`` is the min-norm point of ``C − T``, which Wolfe's algorithm (1976) finds from
the support map alone: it keeps a *corral* of at most seven affinely independent vertices (in
six dimensions) with positive weights whose affine hull's min-norm point is the current iterate;
each major step adds the vertex the support map gives against the iterate, and minor steps drop
vertices whose affine weight turns non-positive. It ends when no vertex improves on the iterate
by more than a relative ``1e-15`` of the wrenches' squared size (the gap bounds the squared
distance's error by twice that), when a major step no longer lowers the iterate's squared norm
by that much (round- off can make it cycle among a face's vertices: at fig10's final grasp it
did so for every one of the 200 steps allowed, 40 times the work), and at most ``MAX_MAJOR``
steps. The corral's weights give each column's weight ``λ``, the closest point's representation
``W λ*`` that the task error's gradient needs.

Determinism (docs/conventions.md, Decisions): the support map takes, per contact, the first
column within ``1e-12 |d| |w|`` of the best (none when the best is within that of zero), so a
tie between symmetric columns is decided by their order, not by round-off.

:func:`closest_point` is written in plain scalar Python that numba compiles unchanged
(:mod:`mansoc.domain._compiled`), so the numpy path and the compiled path run the same
operations in the same order, and neither calls BLAS: the distance does not change with the
BLAS build. :mod:`mansoc.domain.wrench_set` holds the definition it is checked against (a QP).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["HELPERS", "MAX_CORRAL", "MAX_MAJOR", "MET", "closest_point"]

MET = 1e-6
"""A requirement this near the wrench set (a distance, scaled units) counts as met for the
plateau tie-break: its distance is round-off of the closest point, its direction noise."""

MAX_MAJOR = 200
"""Major steps at most (a six-dimensional polytope needs a few dozen at worst)."""

MAX_CORRAL = 8
"""Room for the corral: seven affinely independent points in six dimensions, plus the new one."""

_GAP = 1e-15
_TIE = 1e-12
_WEIGHT = 1e-13


HELPERS = (
    "_column_norms",
    "_support",
    "_known",
    "_affine_minimum",
    "_step_back",
    "_minor_cycles",
    "_result",
)
"""The functions :func:`closest_point` calls: the compiled path compiles them with it."""


def closest_point(
    w_mat: NDArray[np.float64],
    k: int,
    m: int,
    target: NDArray[np.float64],
    weights: NDArray[np.float64],
    closest: NDArray[np.float64],
) -> float:
    """The squared distance from ``target`` (6,) to the wrench set of ``k`` contacts with ``m``
    columns each (``w_mat`` ``(6, k·m)``, contact ``j``'s columns at ``j·m …``). Fills
    ``weights`` ``(k·m,)`` with the closest point's column weights (each contact's sum ≤ 1) and
    ``closest`` ``(6,)`` with the closest point ``W λ*``."""
    n = k * m
    for c in range(n):
        weights[c] = 0.0
    tnorm2 = 0.0
    for i in range(6):
        closest[i] = 0.0
        tnorm2 += target[i] * target[i]
    if tnorm2 == 0.0 or k == 0:
        return tnorm2
    colmax = np.zeros(k)
    size2 = _column_norms(w_mat, k, m, colmax, tnorm2)
    pts = np.zeros((MAX_CORRAL, 6))  # corral points: vertex − target
    pick = np.full((MAX_CORRAL, k), -1, dtype=np.int64)  # each vertex's column per contact
    wts = np.zeros(MAX_CORRAL)
    x = np.zeros(6)
    d = np.zeros(6)
    p = np.zeros(6)
    choice = np.full(k, -1, dtype=np.int64)
    scratch = (np.zeros((6, MAX_CORRAL)), np.zeros((MAX_CORRAL, MAX_CORRAL)), np.zeros(MAX_CORRAL))
    alpha = np.zeros(MAX_CORRAL)
    for i in range(6):  # the first vertex: the support along the target
        d[i] = target[i]
    size = 0
    last_xx = math.inf
    major = 0
    while major < MAX_MAJOR:
        major += 1
        _support(w_mat, k, m, target, d, colmax, choice, p)
        if size > 0:
            xx = 0.0
            xp = 0.0
            pp = 0.0
            for i in range(6):
                xx += x[i] * x[i]
                xp += x[i] * p[i]
                pp += p[i] * p[i]
            if xx - xp <= _GAP * max(size2, pp):
                break
            if _known(pick, size, choice, k) or size >= MAX_CORRAL:
                break  # round-off stagnation: the iterate stands
        for i in range(6):
            pts[size, i] = p[i]
        for j in range(k):
            pick[size, j] = choice[j]
        wts[size] = 1.0 if size == 0 else 0.0
        size += 1
        if size > 1:
            size, stalled = _minor_cycles(pts, pick, wts, alpha, scratch, size, size2, k)
            if stalled:
                break
        for i in range(6):
            s = 0.0
            for a in range(size):
                s += wts[a] * pts[a, i]
            x[i] = s
        xx = 0.0
        for i in range(6):
            xx += x[i] * x[i]
        if xx <= 1e-30 * size2:
            break  # the target is in the set
        if xx > last_xx - _GAP * size2:
            break  # no progress: round-off cycling among the face's vertices, the iterate stands
        last_xx = xx
        for i in range(6):
            d[i] = -x[i]
    return _result(target, pts, pick, wts, size, k, m, weights, closest)


def _column_norms(
    w_mat: NDArray[np.float64], k: int, m: int, colmax: NDArray[np.float64], total: float
) -> float:
    """Each contact's largest column norm into ``colmax``; ``total`` plus their squares."""
    for j in range(k):
        biggest = 0.0
        for c in range(m):
            s = 0.0
            for i in range(6):
                s += w_mat[i, j * m + c] * w_mat[i, j * m + c]
            biggest = max(biggest, s)
        colmax[j] = math.sqrt(biggest)
        total += biggest
    return total


def _support(
    w_mat: NDArray[np.float64],
    k: int,
    m: int,
    target: NDArray[np.float64],
    d: NDArray[np.float64],
    colmax: NDArray[np.float64],
    choice: NDArray[np.int64],
    p: NDArray[np.float64],
) -> None:
    """The support map along ``d``: per contact none or the first column within the tie of
    the best, into ``choice`` (−1: none); ``p`` the vertex less the target."""
    dnorm = 0.0
    for i in range(6):
        dnorm += d[i] * d[i]
    dnorm = math.sqrt(dnorm)
    for i in range(6):
        p[i] = -target[i]
    for j in range(k):
        tie = _TIE * dnorm * colmax[j]
        best = -math.inf
        for c in range(m):
            s = 0.0
            for i in range(6):
                s += d[i] * w_mat[i, j * m + c]
            best = max(best, s)
        choice[j] = -1
        if best > tie:
            for c in range(m):
                s = 0.0
                for i in range(6):
                    s += d[i] * w_mat[i, j * m + c]
                if s >= best - tie:
                    choice[j] = c
                    break
            for i in range(6):
                p[i] += w_mat[i, j * m + choice[j]]


def _known(pick: NDArray[np.int64], size: int, choice: NDArray[np.int64], k: int) -> bool:
    """Whether the vertex ``choice`` is already in the corral."""
    known = False
    for a in range(size):
        same = True
        for j in range(k):
            same = same and pick[a, j] == choice[j]
        known = known or same
    return known


def _minor_cycles(
    pts: NDArray[np.float64],
    pick: NDArray[np.int64],
    wts: NDArray[np.float64],
    alpha: NDArray[np.float64],
    scratch: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    size: int,
    size2: float,
    k: int,
) -> tuple[int, bool]:
    """Minor cycles: the affine min-norm point of the corral, stepping back into the convex
    hull while some affine weight is not positive. The corral's new size, and whether it
    stalled (the newest point in the corral's affine hull to round-off: dropped)."""
    q, r, z = scratch
    while True:
        if not _affine_minimum(pts, size, size2, q, r, z, alpha):
            return size - 1, True
        positive = True
        for a in range(size):
            positive = positive and alpha[a] > _WEIGHT
        if positive:
            for a in range(size):
                wts[a] = alpha[a]
            return size, False
        size = _step_back(pts, pick, wts, alpha, size, k)
        if size == 1:
            return size, False


def _affine_minimum(
    pts: NDArray[np.float64],
    size: int,
    size2: float,
    q: NDArray[np.float64],
    r: NDArray[np.float64],
    z: NDArray[np.float64],
    alpha: NDArray[np.float64],
) -> bool:
    """The affine weights ``alpha`` of the corral's min-norm point, ``x = s0 + D β`` with
    ``D = [s_a − s0]`` by Gram–Schmidt on ``D``; False where ``D`` is degenerate."""
    dims = size - 1
    for a in range(dims):
        for i in range(6):
            q[i, a] = pts[a + 1, i] - pts[0, i]
        for b in range(a):
            s = 0.0
            for i in range(6):
                s += q[i, b] * q[i, a]
            r[b, a] = s
            for i in range(6):
                q[i, a] -= s * q[i, b]
        s = 0.0
        for i in range(6):
            s += q[i, a] * q[i, a]
        s = math.sqrt(s)
        r[a, a] = s
        if not s > 1e-12 * math.sqrt(size2):
            return False
        for i in range(6):
            q[i, a] /= s
    for a in range(dims):
        s = 0.0
        for i in range(6):
            s += q[i, a] * pts[0, i]
        z[a] = -s
    for a in range(dims - 1, -1, -1):
        s = z[a]
        for b in range(a + 1, dims):
            s -= r[a, b] * alpha[b + 1]
        alpha[a + 1] = s / r[a, a]
    total = 0.0
    for a in range(1, size):
        total += alpha[a]
    alpha[0] = 1.0 - total
    return True


def _step_back(
    pts: NDArray[np.float64],
    pick: NDArray[np.int64],
    wts: NDArray[np.float64],
    alpha: NDArray[np.float64],
    size: int,
    k: int,
) -> int:
    """Step from ``wts`` toward ``alpha`` until a weight reaches zero, drop the zeros and
    renormalise; the corral's new size."""
    theta = 1.0
    for a in range(size):
        if alpha[a] <= _WEIGHT and wts[a] - alpha[a] > 0:
            theta = min(theta, wts[a] / (wts[a] - alpha[a]))
    for a in range(size):
        wts[a] = (1.0 - theta) * wts[a] + theta * alpha[a]
    keep = 0
    for a in range(size):
        if wts[a] > _WEIGHT:
            for i in range(6):
                pts[keep, i] = pts[a, i]
            for j in range(k):
                pick[keep, j] = pick[a, j]
            wts[keep] = wts[a]
            keep += 1
    if keep == 0:  # cannot happen in exact arithmetic; keep the best point
        keep = 1
        wts[0] = 1.0
    total = 0.0
    for a in range(keep):
        total += wts[a]
    for a in range(keep):
        wts[a] /= total
    return keep


def _result(
    target: NDArray[np.float64],
    pts: NDArray[np.float64],
    pick: NDArray[np.int64],
    wts: NDArray[np.float64],
    size: int,
    k: int,
    m: int,
    weights: NDArray[np.float64],
    closest: NDArray[np.float64],
) -> float:
    """The corral's column weights into ``weights``, its point into ``closest``, and the
    squared distance."""
    for a in range(size):
        for j in range(k):
            c = pick[a, j]
            if c >= 0:
                weights[j * m + c] += wts[a]
    dist2 = 0.0
    for i in range(6):
        s = target[i]
        for a in range(size):
            s += wts[a] * pts[a, i]
        closest[i] = s
        r_i = target[i] - s
        dist2 += r_i * r_i
    return dist2
