"""A mesh's signed distance sampled on a grid, for clearance checks (docs/meshes.md).

The planner asks, many times a step, how far the finger links are from the object (its virtual
object, inflated by the clearance). On an analytic shape that is a formula; on a mesh an exact
query costs ~0.3 ms a point. So the signed distance is worked out once per object on a regular
grid (:func:`build_distance_grid`) and sampled by trilinear interpolation
(:meth:`DistanceGrid.sample`).

**At the nodes the values are exact** within ``band`` of the surface. Each node's distance is
the least over the triangles whose bounding boxes, grown by ``band``, hold it: the closest point
on a triangle by Ericson's region test. Its sign comes from the **angle-weighted pseudo-normal**
of the closest feature (Bærentzen and Aanæs): the face's normal for a point inside a face, the
sum of the two faces' normals on an edge, the angle-weighted vertex normal at a vertex. That
sign is right for any point of a closed, consistently wound mesh. Nodes farther than ``band``
from the surface hold ``±band`` (the sign by flood fill from the grid's border), so a sample
there says "at least ``band`` away", which is all a clearance check needs. Between nodes the
interpolation errs by up to about a quarter of the spacing where the distance has a kink (near
an edge, or midway between two faces) and far less on smooth stretches: 0.3–0.8 mm at 2 mm
spacing on the shipped objects (tests/domain/test_distance_grid.py). Outside the grid a sample
is the value at the nearest node on the grid's border plus the distance to it: never less than
the margin the grid was built with.

Negative inside, as the analytic shapes' ``signed_distance``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from mansoc.domain.mesh import MeshSurface

__all__ = ["DistanceGrid", "build_distance_grid"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class DistanceGrid:
    """Signed distances (m, negative inside) at the nodes ``origin + spacing · (i, j, k)``."""

    origin: FloatArray
    spacing: float
    values: FloatArray  # (nx, ny, nz)
    band: float

    def sample(self, points: ArrayLike) -> FloatArray:
        """The signed distance at each of ``points`` ``(..., 3)``, trilinear between nodes."""
        p = np.asarray(points, dtype=float)
        shape = p.shape[:-1]
        q = p.reshape(-1, 3)
        top = np.array(self.values.shape, dtype=float) - 1.0
        g = (q - self.origin) / self.spacing
        inside = np.clip(g, 0.0, top)
        outside = np.linalg.norm((g - inside) * self.spacing, axis=1)
        # Trilinear (order 1, no prefilter: the nodes' values themselves), in one C loop.
        out = ndimage.map_coordinates(
            self.values, inside.T, order=1, mode="nearest", prefilter=False
        )
        return np.asarray((out + outside).reshape(shape), dtype=float)


def build_distance_grid(
    mesh: MeshSurface, spacing: float, margin: float, band: float | None = None
) -> DistanceGrid:
    """The grid over the mesh's bounding box grown by ``margin``, nodes ``spacing`` apart,
    exact within ``band`` (default: ``margin``) of the surface (module doc)."""
    if not (spacing > 0 and margin > 0):
        raise ValueError("a distance grid needs a positive spacing and margin")
    band = margin if band is None else band
    lo = mesh.vertices.min(axis=0) - margin
    hi = mesh.vertices.max(axis=0) + margin
    counts = np.ceil((hi - lo) / spacing).astype(int) + 1
    best = np.full(tuple(counts), math.inf)
    sign = np.zeros(tuple(counts))
    pseudo = _pseudo_normals(mesh)
    axes = [lo[i] + spacing * np.arange(counts[i]) for i in range(3)]
    for face in range(len(mesh.faces)):
        tri = mesh.triangle(face)
        a = np.maximum(np.floor((tri.min(axis=0) - band - lo) / spacing).astype(int), 0)
        b = np.minimum(np.ceil((tri.max(axis=0) + band - lo) / spacing).astype(int), counts - 1)
        xs, ys, zs = (axes[i][a[i] : b[i] + 1] for i in range(3))
        nodes = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
        closest, feature = _closest_on_triangle(nodes, tri)
        gap = nodes - closest
        dist = np.linalg.norm(gap, axis=1)
        normals = pseudo[face][feature]  # (n, 3): the closest feature's pseudo-normal
        side = np.where(np.einsum("ij,ij->i", gap, normals) >= 0.0, 1.0, -1.0)
        block = (slice(a[0], b[0] + 1), slice(a[1], b[1] + 1), slice(a[2], b[2] + 1))
        shape = (len(xs), len(ys), len(zs))
        dist, side = dist.reshape(shape), side.reshape(shape)
        closer = dist < best[block]
        best[block] = np.where(closer, dist, best[block])
        sign[block] = np.where(closer, side, sign[block])
    near = best <= band
    values = np.where(near, sign * np.where(near, best, 0.0), band)
    # Beyond the band, outside is what the border reaches without crossing the band.
    labels, _ = ndimage.label(~near)
    border = np.unique(
        np.concatenate(
            [
                labels[0].ravel(),
                labels[-1].ravel(),
                labels[:, 0].ravel(),
                labels[:, -1].ravel(),
                labels[:, :, 0].ravel(),
                labels[:, :, -1].ravel(),
            ]
        )
    )
    far_inside = ~near & ~np.isin(labels, border[border > 0])
    values = np.where(far_inside, -band, values)
    return DistanceGrid(lo, float(spacing), np.asarray(values, dtype=float), float(band))


def _pseudo_normals(mesh: MeshSurface) -> FloatArray:
    """Per face, the angle-weighted pseudo-normals of its seven features ``(F, 7, 3)``: 0 the
    face, 1–3 its vertices, 4–6 its edges (edge ``k`` from vertex ``k`` to ``k + 1``)."""
    faces, fn = mesh.faces, mesh.face_normals
    tri = mesh.vertices[faces]
    angles = np.empty(faces.shape)
    for k in range(3):
        u = tri[:, (k + 1) % 3] - tri[:, k]
        w = tri[:, (k + 2) % 3] - tri[:, k]
        cos = np.einsum("ij,ij->i", u, w) / (np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1))
        angles[:, k] = np.arccos(np.clip(cos, -1.0, 1.0))
    vertex = np.zeros((len(mesh.vertices), 3))
    for k in range(3):
        np.add.at(vertex, faces[:, k], angles[:, k, None] * fn)
    out = np.empty((len(faces), 7, 3))
    out[:, 0] = fn
    out[:, 1:4] = vertex[faces]
    for k in range(3):
        other = mesh.neighbours[:, k]
        out[:, 4 + k] = fn + np.where(other[:, None] >= 0, fn[np.maximum(other, 0)], fn)
    return out


def _closest_on_triangle(p: FloatArray, tri: FloatArray) -> tuple[FloatArray, NDArray[np.intp]]:
    """The closest point of triangle ``tri`` to each of ``p`` ``(n, 3)``, and which feature it
    lies on (0 the face, 1–3 a vertex, 4–6 an edge; :func:`_pseudo_normals`' order) — Ericson's
    region test, vectorised."""
    a, b, c = tri
    ab, ac = b - a, c - a
    ap = p - a
    d1, d2 = ap @ ab, ap @ ac
    bp = p - b
    d3, d4 = bp @ ab, bp @ ac
    cp = p - c
    d5, d6 = cp @ ab, cp @ ac
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    n = len(p)
    out = np.empty((n, 3))
    feature = np.zeros(n, dtype=np.intp)
    done = np.zeros(n, dtype=bool)

    def take(mask: NDArray[np.bool_], points: FloatArray, which: int) -> None:
        m = mask & ~done
        out[m] = points[m] if points.ndim == 2 else points
        feature[m] = which
        done[m] = True

    with np.errstate(divide="ignore", invalid="ignore"):
        take((d1 <= 0) & (d2 <= 0), a, 1)
        take((d3 >= 0) & (d4 <= d3), b, 2)
        take((d6 >= 0) & (d5 <= d6), c, 3)
        t_ab = d1 / (d1 - d3)
        take((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + t_ab[:, None] * ab, 4)
        t_ac = d2 / (d2 - d6)
        take((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + t_ac[:, None] * ac, 6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        take((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + t_bc[:, None] * (c - b), 5)
        denom = va + vb + vc
        v = vb / denom
        w = vc / denom
        take(np.ones(n, dtype=bool), a + v[:, None] * ab + w[:, None] * ac, 0)
    return out, feature
