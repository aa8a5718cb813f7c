"""Ferrari–Canny grasp quality (docs/conventions.md, Task error).

``epsilon`` is the radius of the largest origin-centred ball inside the convex hull (Qhull, via
``scipy.spatial.ConvexHull``) of every contact's friction-pyramid edge wrenches — for a point
contact with friction ``F1 ± μ t1`` and ``F1 ± μ t2`` — with the same torque scale as the task
error. It is 0 when the edges do not span the 6-D wrench space or the origin is not strictly
inside their hull.

Qhull is asked first without pre-merging (``Q0``): in 6-D its default exact pre-merges (``Qx``)
take about three times as long, and a planning run computes epsilon at every contact step. That
hull is kept only when it proves itself — every facet has its neighbours (the triangulated
surface is closed) and no point lies outside any facet's hyperplane — which makes every facet a
supporting hyperplane of the true hull and the closed surface all of its boundary, so the
smallest facet distance is epsilon. Otherwise (a precision error, a point outside) Qhull runs
again with its defaults.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError

from mansoc.domain.geometry import FloatArray

__all__ = ["ferrari_canny_epsilon", "hull_facets"]

_INTERIOR_TOLERANCE = 1e-12
_OUTSIDE_TOLERANCE = 1e-10  # relative to the largest coordinate: Qhull's round-off is ~1e-15


def hull_facets(points: FloatArray, *, merge: bool = False) -> FloatArray | None:
    """Qhull's facet equations ``[unit normal, offset]`` (``normal·x + offset <= 0`` inside) of
    the hull of ``points`` (N, d); without pre-merging when that hull holds (module docstring)
    unless ``merge``; None when Qhull cannot build a hull."""
    if not merge:
        try:
            hull = ConvexHull(points, qhull_options="Q0")
        except QhullError:
            pass
        else:
            if _holds(points, hull.equations, hull.neighbors):
                return np.asarray(hull.equations, dtype=float)
    try:
        return np.asarray(ConvexHull(points).equations, dtype=float)
    except QhullError:
        return None


def _holds(points: FloatArray, equations: FloatArray, neighbors: NDArray[np.intc]) -> bool:
    """Whether an unmerged hull proves itself: closed (every facet has all its neighbours) and
    no point beyond a facet's hyperplane by more than round-off."""
    scale = max(1.0, float(np.abs(points).max()))
    outside = float((points @ equations[:, :-1].T + equations[:, -1]).max())
    return bool((neighbors >= 0).all()) and outside <= _OUTSIDE_TOLERANCE * scale


def ferrari_canny_epsilon(edge_wrenches: ArrayLike) -> float:
    """Epsilon of edge wrenches given as ``(k, 6, m)`` per contact or ``(6, N)`` columns."""
    w = np.asarray(edge_wrenches, dtype=float)
    if w.ndim == 3 and w.shape[0] < 3:
        # Two point contacts never resist a moment about the line through them: rank <= 5.
        return 0.0
    points = np.moveaxis(w, -2, -1).reshape(-1, 6) if w.ndim == 3 else w.T
    if points.shape[0] < 7 or np.linalg.matrix_rank(points, tol=1e-9) < 6:
        return 0.0
    facets = hull_facets(np.ascontiguousarray(points))
    if facets is None:
        return 0.0
    radius = float((-facets[:, -1]).min())
    return radius if radius > _INTERIOR_TOLERANCE else 0.0
