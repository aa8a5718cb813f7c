"""Triangle meshes as contact surfaces (docs/meshes.md).

A mesh has no global surface coordinates, so a contact on it lives at a **surface point**: a
face and barycentric coordinates on it (:class:`MeshPoint`). What the analytic shapes give as
functions of ``(u, v)`` a mesh gives at a surface point, in the **local tangent frame** there:

- the point ``p``: the face point lifted along its normal onto a smooth surface over the
  faces (:func:`_lifted`; a flat face is not lifted);
- the **inward normal** ``n``: the face's corner normals interpolated with the barycentric
  coordinates and normalised — smooth across edges, so the contact wrenches have derivatives
  and the Object Prerogative's gradient means something. A corner's normal is the
  angle-weighted mean of the normals of the faces round its vertex that lie within the
  **crease angle** (:data:`CREASE_DEG`) of its own face: a smooth surface's facets blend, a
  sharp feature (a box's edge, a cylinder's rim) stays sharp;
- the tangents: ``t2`` is the object's ``z`` axis projected onto the tangent plane (its ``x``
  axis where the normal is within ~25° of ``z``), ``t1 = n × t2``: on the side of a mesh
  cylinder this is the analytic cylinder's frame, ``t1`` along ``u`` and ``t2`` along ``v``;
- ``∂/∂u`` and ``∂/∂v``: the derivatives along the face-plane motion of a step ``du t1 + dv
  t2`` projected onto the face — ``∂p`` the lifted point's rate along it, ``∂n`` from the
  interpolation, both exact (:func:`frame_at`).

A step of ``(du, dv)`` moves a contact by :func:`walk`: the straightest geodesic — along the
face in the projected direction, across each edge it meets into the next face, the direction
unfolded about the shared edge (its component along the edge kept, the rest turned into the
new face's plane), until the step's length is used up. A walk stops at a boundary edge of a
mesh that is not closed. A contact walks over a sharp edge like any other, but its normal
jumps there from one side's to the other's: the wrenches have no derivative across a crease,
and the Object Prerogative's gradient, taken on one side, does not see the other. So a contact
system offers its **crossings** (:meth:`MeshContactSystem.crossings`): each contact walked
straight until just past a crease, which the prerogative tries where it stalls. A mesh may also
have a **fillet**: its creases' normals blended over a width on each side, a rounded edge
(:func:`_blended`; docs/meshes.md).

**A contact system on a mesh** (:func:`mesh_contacts`) is a
:class:`~mansoc.domain.grasp.ContactSystem` whose contacts are surface points and whose
``(u, v)`` are the local coordinates at them — 0 at the points themselves. Its frame, wrenches,
derivative wrenches, task error and epsilon are the contact system's, from the mesh's frames;
``moved(du, dv)`` walks each contact by its step and gives the system at the new points. So the
Object Prerogative's migration (:func:`mansoc.domain.conditioning.migrate`), which steps from
``(u, v)`` to ``(u + du, v + dv)``, migrates contacts over a mesh as it does over a cylinder.

Everything here is arrays in, arrays out; :class:`MeshSurface` is a frozen dataclass built once
per object (from a file by :func:`mansoc.config.meshes.load_mesh`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal, NamedTuple

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from mansoc.domain import _bindings, kernels
from mansoc.domain.contact import PointContactWithFriction
from mansoc.domain.geometry import cross
from mansoc.domain.grasp import ContactSystem, GraspObject
from mansoc.domain.objects import KernelShape, SurfaceFrame
from mansoc.errors import ModelError

__all__ = [
    "MeshContactSystem",
    "MeshObject",
    "MeshPoint",
    "MeshSurface",
    "crossing_depth",
    "frame_at",
    "frames_at",
    "mesh_contacts",
    "mesh_object",
    "walk",
    "walk_across",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_POLAR = 0.9  # |n · z| above this: the tangents are referred to x instead of z
CREASE_DEG = 45.0  # faces meeting at more than this are a sharp feature: normals not blended
CROSSING_DIRECTIONS = 8  # the straight walks a contact tries across creases (crossings)
CROSSING_REACH = 2.0  # … each at most this many ρ long
PHONG_ALPHA = 0.5  # the lift's share of Phong's displacement: exact on a circle to 2nd order


def crossing_depth(surface: MeshSurface) -> float:
    """How far past a crease a crossing puts a contact (m): beyond the fillet, onto the far
    face proper — twice the fillet, and at least a tenth of ρ."""
    return max(2.0 * surface.fillet, 0.1 * surface.torque_scale)


class MeshPoint(NamedTuple):
    """A point on a mesh: its face and barycentric coordinates (summing to 1, each ≥ 0)."""

    face: int
    bary: tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class MeshSurface:
    """A triangle mesh in the object frame (centre of mass at the origin), its outward corner
    normals (module doc) and each face's neighbour across each of its edges (edge ``k`` runs
    from vertex ``k`` to vertex ``k + 1``; −1: a boundary)."""

    vertices: FloatArray
    faces: IntArray
    corner_normals: FloatArray  # (F, 3, 3): a face's outward normal at each corner
    face_normals: FloatArray
    neighbours: IntArray
    torque_scale: float
    watertight: bool
    fillet: float  # m: a crease's normal is blended over this distance on each side (0: sharp)
    creases: tuple[tuple[_Crease, ...], ...]  # each face's crease groups (:func:`_creases`)
    _mesh: trimesh.Trimesh = field(repr=False)

    @classmethod
    def from_arrays(
        cls,
        vertices: ArrayLike,
        faces: ArrayLike,
        torque_scale: float | None = None,
        fillet: float = 0.0,
    ) -> MeshSurface:
        """A surface of ``vertices`` ``(V, 3)`` (m, object frame) and ``faces`` ``(F, 3)``
        (counter-clockwise seen from outside); ``torque_scale`` ρ by default half the smallest
        extent of the oriented bounding box (a cylinder's or a sphere's radius); ``fillet``
        the width over which a crease's normals are blended (m; 0, the default, keeps creases
        sharp)."""
        v = np.asarray(vertices, dtype=float)
        f = np.asarray(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise ModelError("a mesh needs vertices (V, 3) and at least one face (F, 3)")
        if not np.isfinite(v).all():
            raise ModelError("a mesh's vertices must be finite")
        if f.min() < 0 or f.max() >= len(v):
            raise ModelError("a mesh's faces must index its vertices")
        mesh = trimesh.Trimesh(v, f, process=False, validate=False)
        if not bool(np.all(np.asarray(mesh.area_faces) > 0)):
            raise ModelError("a face of the mesh has no area (a degenerate mesh)")
        if torque_scale is None:
            torque_scale = 0.5 * float(np.min(mesh.bounding_box_oriented.primitive.extents))
        if not (math.isfinite(torque_scale) and torque_scale > 0):
            raise ModelError("a mesh's torque scale must be a positive finite number")
        if not (math.isfinite(fillet) and fillet >= 0):
            raise ModelError("a mesh's fillet must be a finite length, 0 or more")
        face_normals = np.asarray(mesh.face_normals, dtype=float)
        corners = _corner_normals(
            f, face_normals, np.asarray(mesh.face_angles, dtype=float), len(v)
        )
        neighbours = _neighbours(f)
        return cls(
            v,
            f,
            corners,
            face_normals,
            neighbours,
            float(torque_scale),
            bool(mesh.is_watertight),
            float(fillet),
            _creases(v, f, face_normals, corners, neighbours) if fillet > 0 else ((),) * len(f),
            mesh,
        )

    @property
    def size(self) -> float:
        """The bounding box's diagonal (m): the scale of the mesh's tolerances."""
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        return float(np.linalg.norm(hi - lo))

    @cached_property
    def walk_tables(self) -> _WalkTables:
        """Per-face tables for :func:`walk` (worked out on the first walk)."""
        return _walk_tables(self)

    @cached_property
    def crease_edges(self) -> tuple[FloatArray, FloatArray]:
        """Every crease edge (faces more than :data:`CREASE_DEG` apart) as a start ``(E, 3)``
        and a vector ``(E, 3)``."""
        fi, k = np.nonzero(
            self.walk_tables.crease & (self.neighbours > np.arange(len(self.faces))[:, None])
        )
        a, b = self.faces[fi, k], self.faces[fi, (k + 1) % 3]
        return self.vertices[a], self.vertices[b] - self.vertices[a]

    def crease_distance(self, point: ArrayLike) -> float:
        """The straight-line distance from ``point`` to the nearest crease (∞: none) — no walk
        over the surface to a crease is shorter."""
        starts, vectors = self.crease_edges
        if not len(starts):
            return math.inf
        x = np.asarray(point, dtype=float)
        t = np.einsum("ij,ij->i", x - starts, vectors) / np.einsum("ij,ij->i", vectors, vectors)
        nearest = starts + np.clip(t, 0.0, 1.0)[:, None] * vectors
        return float(np.min(np.linalg.norm(x - nearest, axis=1)))

    def triangle(self, face: int) -> FloatArray:
        return np.asarray(self.vertices[self.faces[face]], dtype=float)

    def point(self, at: MeshPoint) -> FloatArray:
        """The surface point's position (object frame, m)."""
        return np.asarray(np.asarray(at.bary) @ self.triangle(at.face), dtype=float)

    def closest(self, points: ArrayLike) -> list[MeshPoint]:
        """The surface point closest to each of ``points`` ``(N, 3)`` (trimesh's query)."""
        q = np.atleast_2d(np.asarray(points, dtype=float))
        near, _, faces = trimesh.proximity.closest_point(self._mesh, q)  # type: ignore[no-untyped-call]
        return [
            MeshPoint(face, _bary_of(self.triangle(face), x))
            for x, face in zip(
                np.asarray(near, dtype=float), np.asarray(faces).tolist(), strict=True
            )
        ]

    def signed_distance(self, points: ArrayLike) -> FloatArray:
        """Distance of each point to the surface (m): negative inside, as the analytic shapes
        have it (trimesh's sign is the other way round)."""
        q = np.atleast_2d(np.asarray(points, dtype=float))
        inside_positive = trimesh.proximity.signed_distance(self._mesh, q)  # type: ignore[no-untyped-call]
        return -np.asarray(inside_positive, dtype=np.float64)


def _corner_normals(
    faces: IntArray, face_normals: FloatArray, angles: FloatArray, n_vertices: int
) -> FloatArray:
    """Each face corner's outward normal: the angle-weighted mean of the normals of the faces
    round the corner's vertex within :data:`CREASE_DEG` of the corner's own face."""
    cos_crease = math.cos(math.radians(CREASE_DEG))
    out = np.empty((len(faces), 3, 3))
    order = np.argsort(faces.ravel(), kind="stable")
    corner_vertex = faces.ravel()[order]
    starts = np.searchsorted(corner_vertex, np.arange(n_vertices + 1))
    for vertex in range(n_vertices):
        corners = order[starts[vertex] : starts[vertex + 1]]  # flat indices f * 3 + k
        if len(corners) == 0:
            continue
        around = corners // 3
        normals = face_normals[around]
        weighted = normals * angles.ravel()[corners][:, None]
        close = (normals @ normals.T) >= cos_crease  # row: the corner's face; column: a face
        blended = close.astype(float) @ weighted
        blended /= np.linalg.norm(blended, axis=1, keepdims=True)
        out.reshape(-1, 3)[corners] = blended
    return out


def _neighbours(faces: IntArray) -> IntArray:
    """For each face and each edge ``k`` (vertex ``k`` → ``k + 1``), the face across it."""
    out = np.full(faces.shape, -1, dtype=np.int64)
    seen: dict[tuple[int, int], tuple[int, int]] = {}
    for fi, tri in enumerate(faces.tolist()):
        for k in range(3):
            a, b = tri[k], tri[(k + 1) % 3]
            other = seen.pop((b, a), None)  # the same edge, run the other way by its neighbour
            if other is None:
                seen[(a, b)] = (fi, k)
            else:
                out[fi, k] = other[0]
                out[other[0], other[1]] = fi
    return out


class _Crease(NamedTuple):
    """Crease edges near a face whose far sides face one way (one group: the nearest counts).
    Edge ``k`` runs from ``start[k]`` along ``edge[k]``; the far side's corner normals at its
    ends are ``far[k]`` ``(2, 3)``."""

    start: FloatArray  # (E, 3)
    edge: FloatArray  # (E, 3)
    far: FloatArray  # (E, 2, 3)


def _crease_mask(face_normals: FloatArray, neighbours: IntArray) -> NDArray[np.bool_]:
    """``(F, 3)``: whether edge ``k`` of each face is a crease — its neighbour's face more
    than :data:`CREASE_DEG` away (a boundary edge is none)."""
    across = face_normals[np.maximum(neighbours, 0)]
    dots = np.einsum("fj,fkj->fk", face_normals, across)
    return np.asarray((neighbours >= 0) & (dots < math.cos(math.radians(CREASE_DEG))))


def _creases(
    vertices: FloatArray,
    faces: IntArray,
    face_normals: FloatArray,
    corners: FloatArray,
    neighbours: IntArray,
) -> tuple[tuple[_Crease, ...], ...]:
    """For each face, the crease edges that touch one of its vertices (a fillet near a corner
    must see the creases of the faces round it too), grouped by the direction their far side
    faces: a group is one crease line (a cylinder's rim is many edges), and a point is blended
    with its nearest edge in each group."""
    cos_crease = math.cos(math.radians(CREASE_DEG))
    # Each crease edge once: (face, edge k, neighbour).
    edges = [
        (fi, k, int(neighbours[fi, k]))
        for fi, k in np.argwhere(_crease_mask(face_normals, neighbours)).tolist()
        if neighbours[fi, k] > fi
    ]
    at_vertex: dict[int, list[int]] = {}
    for index, (fi, k, _) in enumerate(edges):
        for vertex in (faces[fi, k], faces[fi, (k + 1) % 3]):
            at_vertex.setdefault(int(vertex), []).append(index)
    out: list[tuple[_Crease, ...]] = []
    for fi in range(len(faces)):
        near = sorted({e for vertex in faces[fi].tolist() for e in at_vertex.get(vertex, [])})
        groups: list[tuple[FloatArray, list[tuple[FloatArray, FloatArray, FloatArray]]]] = []
        for index in near:
            f1, k, f2 = edges[index]
            # The far side: the edge's face that faces most unlike this one.
            mine = face_normals[fi]
            far = f2 if mine @ face_normals[f2] < mine @ face_normals[f1] else f1
            a, b = int(faces[f1, k]), int(faces[f1, (k + 1) % 3])
            ka, kb = (int(np.flatnonzero(faces[far] == x)[0]) for x in (a, b))
            entry = (vertices[a], vertices[b] - vertices[a], corners[far][[ka, kb]])
            for direction, members in groups:
                if float(direction @ face_normals[far]) >= cos_crease:
                    members.append(entry)
                    break
            else:
                groups.append((face_normals[far], [entry]))
        out.append(
            tuple(
                _Crease(*(np.array([m[i] for m in members]) for i in range(3)))
                for _, members in groups
            )
        )
    return tuple(out)


def _plane_coordinates(tri: FloatArray, d: FloatArray) -> tuple[float, float]:
    """``(s, t)`` with ``s e1 + t e2`` the projection of ``d`` onto the face's plane (``e1``,
    ``e2`` its edges from vertex 0): the 2 × 2 normal equations, by Cramer's rule."""
    e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
    g11, g12, g22 = float(e1 @ e1), float(e1 @ e2), float(e2 @ e2)
    r1, r2 = float(d @ e1), float(d @ e2)
    det = g11 * g22 - g12 * g12
    if not det > 0:
        raise ModelError("a face of the mesh has no area (a degenerate mesh)")
    return (g22 * r1 - g12 * r2) / det, (g11 * r2 - g12 * r1) / det


def _bary_of(tri: FloatArray, x: FloatArray) -> tuple[float, float, float]:
    """Barycentric coordinates of the point of ``tri``'s plane nearest ``x``, clipped onto the
    triangle (a closest point sits on it up to round-off)."""
    s, t = _plane_coordinates(tri, x - tri[0])
    b = np.clip(np.array([1.0 - s - t, s, t]), 0.0, None)
    b /= b.sum()
    return (float(b[0]), float(b[1]), float(b[2]))


def _reference(n: FloatArray) -> FloatArray:
    """The axis the tangents are referred to at the normal ``n``: z, or x near the poles."""
    return np.array([1.0, 0.0, 0.0]) if abs(float(n[2])) > _POLAR else np.array([0.0, 0.0, 1.0])


def _tangents(n: FloatArray, ref: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``t1``, ``t2`` for the inward normal ``n`` (module doc)."""
    t2 = ref - (ref @ n) * n
    t2 /= np.linalg.norm(t2)
    t1 = cross(n, t2)
    return t1, t2


def _in_face(tri: FloatArray, direction: FloatArray) -> FloatArray:
    """``direction`` projected onto the face's plane."""
    fn = cross(tri[1] - tri[0], tri[2] - tri[0])
    fn /= np.linalg.norm(fn)
    return np.asarray(direction - (direction @ fn) * fn, dtype=float)


def _bary_rate(tri: FloatArray, d: FloatArray) -> FloatArray:
    """The barycentric coordinates' rate of change along the in-plane motion ``d``."""
    s, t = _plane_coordinates(tri, d)
    return np.array([-s - t, s, t])


def frame_at(surface: MeshSurface, at: MeshPoint) -> SurfaceFrame:
    """The surface protocol's frame at ``at`` (:class:`~mansoc.domain.objects.SurfaceFrame`,
    fields ``(3,)``), its derivatives along the local coordinates (module doc): ``n = −N/|N|``
    with ``N`` the blended normal (:func:`_blended`); along an in-plane motion ``d``,
    ``∂n = −(I − n̂ n̂ᵀ) Ṅ / |N|``; the tangents' derivatives follow from ``n``'s."""
    tri = surface.triangle(at.face)
    b = np.asarray(at.bary, dtype=float)
    big_n, rate = _blended(surface, at)
    length = float(np.linalg.norm(big_n))
    if not length > 0:
        raise ModelError(f"face {at.face}: its corner normals cancel (a degenerate mesh)")
    outward = big_n / length
    n = -outward
    ref = _reference(n)
    t1, t2 = _tangents(n, ref)
    p_u, p_v = _in_face(tri, t1), _in_face(tri, t2)

    def dn(d: FloatArray) -> FloatArray:
        r = rate(d)
        return np.asarray(-(r - (r @ outward) * outward) / length, dtype=float)

    def dt(n_d: FloatArray) -> tuple[FloatArray, FloatArray]:
        # t2 = m/|m| with m = ref − (ref·n) n; t1 = n × t2.
        m = ref - (ref @ n) * n
        m_d = -(ref @ n_d) * n - (ref @ n) * n_d
        t2_d = (m_d - (m_d @ t2) * t2) / float(np.linalg.norm(m))
        return cross(n_d, t2) + cross(n, t2_d), t2_d

    n_u, n_v = dn(p_u), dn(p_v)
    (t1_u, t2_u), (t1_v, t2_v) = dt(n_u), dt(n_v)
    p, lift_u, lift_v = _lifted(
        tri[None],
        b[None],
        surface.corner_normals[at.face][None],
        n[None],
        (p_u[None], _bary_rate(tri, p_u)[None], n_u[None]),
        (p_v[None], _bary_rate(tri, p_v)[None], n_v[None]),
    )
    return SurfaceFrame(p[0], n, t1, t2, lift_u[0], lift_v[0], n_u, n_v, t1_u, t1_v, t2_u, t2_v)


_Motion = tuple[FloatArray, FloatArray, FloatArray]  # an in-plane motion d, ḃ along it, ṅ along it


def _lifted(
    tri: FloatArray,
    b: FloatArray,
    corners: FloatArray,
    n: FloatArray,
    along_u: _Motion,
    along_v: _Motion,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The contact points on the smooth surface over the faces, ``(k, 3)``, and their rates
    along the local coordinates: each face point lifted along its normal ``n`` by the normal
    part of Phong's displacement, ``h = D · n`` with ``D = −α Σ b_i ((p − v_i) · N_i) N_i``
    (the corners' ``v_i``, ``N_i``; :data:`PHONG_ALPHA`). Along ``n`` — not along ``D`` — so
    that the point and its normal agree: on a surface of revolution a face point and its
    interpolated normal lie in the same meridian plane, and so does the lifted point. A flat
    face (all its corner normals its own) is not lifted."""
    p = (b[:, :, None] * tri).sum(axis=1)
    w = ((p[:, None, :] - tri) * corners).sum(axis=2)  # (p − v_i) · N_i
    disp = -PHONG_ALPHA * ((b * w)[:, :, None] * corners).sum(axis=1)
    h = _dot(disp, n)

    def rate(motion: _Motion) -> FloatArray:
        d, b_d, n_d = motion
        w_d = (d[:, None, :] * corners).sum(axis=2)
        disp_d = -PHONG_ALPHA * ((b_d * w + b * w_d)[:, :, None] * corners).sum(axis=1)
        h_d = _dot(disp_d, n) + _dot(disp, n_d)
        return np.asarray(d + h_d[:, None] * n + h[:, None] * n_d, dtype=float)

    return np.asarray(p + h[:, None] * n, dtype=float), rate(along_u), rate(along_v)


class _Lean(NamedTuple):
    """One crease group's part of a blended normal at a point (:func:`_blended`)."""

    omega: float  # its weight ω
    slope: float  # dω/dd
    normal: FloatArray  # the far side's normal at the nearest point of the crease
    turn: FloatArray  # that normal's rate along the edge, per unit of the edge's parameter
    edge: FloatArray
    offset: FloatArray  # from the nearest point of the crease to the point
    inside: bool  # the nearest point lies inside the edge (else at an end, fixed)


def _blended(
    surface: MeshSurface, at: MeshPoint
) -> tuple[FloatArray, Callable[[FloatArray], FloatArray]]:
    """The outward normal at ``at`` before normalising, ``N``, and its rate ``Ṅ`` along an
    in-plane motion ``d``. ``N = Σ b_i N_i + Σ_g ω(d_g) F_g``: the corner normals
    interpolated, plus for each crease group near the face (:func:`_creases`) the far side's
    normal ``F_g`` at the nearest point of its nearest edge, ``d_g`` away, weighted by
    ``ω = c / (1 − c)`` with ``c = ½ (1 − d/w)²`` within the fillet ``w`` (0 beyond). On a
    crease ``ω = 1``, the two sides' normals are averaged, and the normal turns continuously
    (with its slope) from one face's to the other's across the fillet; where three faces meet
    at a corner, all three are averaged there."""
    tri = surface.triangle(at.face)
    b = np.asarray(at.bary, dtype=float)
    corners = surface.corner_normals[at.face]
    big_n = b @ corners
    w = surface.fillet
    leans: list[_Lean] = []
    if w > 0 and surface.creases[at.face]:
        p = b @ tri
        for group in surface.creases[at.face]:
            lengths2 = np.einsum("ij,ij->i", group.edge, group.edge)
            t = np.clip(np.einsum("ij,ij->i", p - group.start, group.edge) / lengths2, 0.0, 1.0)
            offsets = p - (group.start + t[:, None] * group.edge)
            dist = np.linalg.norm(offsets, axis=1)
            k = int(np.argmin(dist))
            d = float(dist[k])
            if d >= w:
                continue
            c = 0.5 * (1.0 - d / w) ** 2
            far = group.far[k]
            lean = _Lean(
                omega=c / (1.0 - c),
                slope=-(1.0 - d / w) / w / (1.0 - c) ** 2,  # from dc/dd = −(1 − d/w)/w
                normal=(1.0 - t[k]) * far[0] + t[k] * far[1],
                turn=far[1] - far[0],
                edge=group.edge[k],
                offset=offsets[k],
                inside=bool(0.0 < t[k] < 1.0),
            )
            big_n = big_n + lean.omega * lean.normal
            leans.append(lean)

    def rate(d: FloatArray) -> FloatArray:
        out = _bary_rate(tri, d) @ corners
        for lean in leans:
            t_dot = float(d @ lean.edge) / float(lean.edge @ lean.edge) if lean.inside else 0.0
            moved = d - t_dot * lean.edge  # the offset's rate
            dist = float(np.linalg.norm(lean.offset))
            # On the crease itself the distance grows into the face, whichever way.
            d_dot = float(lean.offset @ moved) / dist if dist > 0 else float(np.linalg.norm(moved))
            out = out + lean.slope * d_dot * lean.normal + lean.omega * t_dot * lean.turn
        return np.asarray(out, dtype=float)

    return big_n, rate


def _tangents_at(surface: MeshSurface, at: MeshPoint) -> tuple[FloatArray, FloatArray]:
    """``t1``, ``t2`` at ``at`` (:func:`frame_at`'s, without the derivatives)."""
    big_n = _blended(surface, at)[0]
    n = -big_n / float(np.linalg.norm(big_n))
    return _tangents(n, _reference(n))


def frames_at(surface: MeshSurface, points: list[MeshPoint]) -> SurfaceFrame:
    """:func:`frame_at` of each of ``points``, stacked: fields ``(k, 3)``, as a contact
    system's frame — worked out for all the points at once where the mesh has no fillet (the
    same arithmetic, element by element, so that no BLAS call decides a last bit)."""
    names = SurfaceFrame.__dataclass_fields__
    if surface.fillet > 0 or not points:
        frames = [frame_at(surface, at) for at in points]
        return SurfaceFrame(
            **{name: np.array([getattr(f, name) for f in frames]).reshape(-1, 3) for name in names}
        )
    faces = np.array([at.face for at in points], dtype=np.int64)
    b = np.array([at.bary for at in points], dtype=float)  # (k, 3)
    return frames_of_rows(surface, faces, b)


def _frames_compiled(
    surface: MeshSurface, faces: IntArray, b: FloatArray
) -> SurfaceFrame | kernels.Declined:
    fields = _bindings.mesh_frames(
        surface.vertices, surface.faces, surface.corner_normals, faces, b, _POLAR, PHONG_ALPHA
    )
    if fields is None:
        raise ModelError("a face's corner normals cancel (a degenerate mesh)")
    return SurfaceFrame(*fields)


@kernels.fast_path(_frames_compiled)
def frames_of_rows(surface: MeshSurface, faces: IntArray, b: FloatArray) -> SurfaceFrame:
    """:func:`frames_at` of the points at ``faces`` ``(k,)`` and barycentric ``b`` ``(k, 3)``
    of a mesh without fillets, all at once; compiled as ``_compiled.mesh_frames`` (the same
    operations in the same order)."""
    tri = surface.vertices[surface.faces[faces]]  # (k, 3, 3)
    corners = surface.corner_normals[faces]
    big_n = (b[:, :, None] * corners).sum(axis=1)
    length = np.sqrt((big_n * big_n).sum(axis=1))
    if not bool(np.all(length > 0)):
        raise ModelError("a face's corner normals cancel (a degenerate mesh)")
    outward = big_n / length[:, None]
    n = -outward
    polar = np.abs(n[:, 2]) > _POLAR
    ref = np.where(polar[:, None], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    m = ref - _dot(ref, n)[:, None] * n
    m_len = np.sqrt((m * m).sum(axis=1))
    t2 = m / m_len[:, None]
    t1 = cross(n, t2)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    fn = cross(e1, e2)
    fn /= np.sqrt((fn * fn).sum(axis=1))[:, None]
    g11, g12, g22 = _dot(e1, e1), _dot(e1, e2), _dot(e2, e2)
    det = g11 * g22 - g12 * g12

    def in_face(d: FloatArray) -> FloatArray:
        return np.asarray(d - _dot(d, fn)[:, None] * fn, dtype=float)

    def bary_rate(d: FloatArray) -> FloatArray:
        r1, r2 = _dot(d, e1), _dot(d, e2)
        s_, t_ = (g22 * r1 - g12 * r2) / det, (g11 * r2 - g12 * r1) / det
        return np.stack([-s_ - t_, s_, t_], axis=1)

    def dn(b_d: FloatArray) -> FloatArray:
        r = (b_d[:, :, None] * corners).sum(axis=1)
        return np.asarray(-(r - _dot(r, outward)[:, None] * outward) / length[:, None])

    def dt(n_d: FloatArray) -> tuple[FloatArray, FloatArray]:
        m_d = -_dot(ref, n_d)[:, None] * n - _dot(ref, n)[:, None] * n_d
        t2_d = (m_d - _dot(m_d, t2)[:, None] * t2) / m_len[:, None]
        return cross(n_d, t2) + cross(n, t2_d), t2_d

    p_u, p_v = in_face(t1), in_face(t2)
    b_u, b_v = bary_rate(p_u), bary_rate(p_v)
    n_u, n_v = dn(b_u), dn(b_v)
    (t1_u, t2_u), (t1_v, t2_v) = dt(n_u), dt(n_v)
    p, lift_u, lift_v = _lifted(tri, b, corners, n, (p_u, b_u, n_u), (p_v, b_v, n_v))
    return SurfaceFrame(p, n, t1, t2, lift_u, lift_v, n_u, n_v, t1_u, t1_v, t2_u, t2_v)


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise dot products of ``(k, 3)`` arrays."""
    return np.asarray((a * b).sum(axis=1), dtype=float)


def walk(surface: MeshSurface, at: MeshPoint, du: float, dv: float) -> MeshPoint:
    """The surface point a step ``du t1 + dv t2`` (m, the local frame at ``at``) reaches along
    the straightest geodesic (module doc)."""
    return _walk(surface, at, du, dv, None)[0]


def walk_across(
    surface: MeshSurface, at: MeshPoint, du: float, dv: float, beyond: float
) -> MeshPoint | None:
    """Where a walk from ``at`` along ``du t1 + dv t2`` (at most its length) stands
    ``beyond`` metres past the first crease it crosses; None when it crosses none."""
    end, crossed = _walk(surface, at, du, dv, beyond)
    return end if crossed else None


class _WalkTables(NamedTuple):
    """What a walk needs of each face, worked out once per mesh (:func:`_walk_tables`)."""

    e1: FloatArray  # (F, 3): the edges from vertex 0
    e2: FloatArray
    gram_inv: FloatArray  # (F, 2, 2): the inverse of the edges' Gram matrix
    edge_unit: FloatArray  # (F, 3, 3): edge k's direction, vertex k → k + 1
    edge_out: FloatArray  # (F, 3, 3): in the face's plane, across edge k, out of the face
    slots: IntArray  # (F, 3, 2): where edge k's two vertices sit in the face across it
    crease: NDArray[np.bool_]  # (F, 3): edge k is a crease


def _walk_tables(surface: MeshSurface) -> _WalkTables:
    tri = surface.vertices[surface.faces]  # (F, 3, 3)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    g11 = np.einsum("ij,ij->i", e1, e1)
    g12 = np.einsum("ij,ij->i", e1, e2)
    g22 = np.einsum("ij,ij->i", e2, e2)
    det = g11 * g22 - g12 * g12
    if not bool(np.all(det > 0)):
        raise ModelError("a face of the mesh has no area (a degenerate mesh)")
    gram_inv = np.stack([np.stack([g22, -g12], -1), np.stack([-g12, g11], -1)], -2)
    gram_inv /= det[:, None, None]
    edges = np.roll(tri, -1, axis=1) - tri  # edge k: vertex k → k + 1
    edge_unit = edges / np.linalg.norm(edges, axis=2, keepdims=True)
    normals = surface.face_normals[:, None, :]
    out = np.cross(edge_unit, normals)  # in the plane, perpendicular to the edge
    third = np.roll(tri, -2, axis=1) - tri  # from vertex k to the vertex opposite edge k
    out *= -np.sign(np.einsum("fkj,fkj->fk", out, third))[:, :, None]  # away from it
    slots = np.full((*surface.faces.shape, 2), -1, dtype=np.int64)
    for fi, row in enumerate(surface.faces.tolist()):
        for k in range(3):
            g = int(surface.neighbours[fi, k])
            if g >= 0:
                other = surface.faces[g].tolist()
                slots[fi, k] = (other.index(row[k]), other.index(row[(k + 1) % 3]))
    crease = _crease_mask(surface.face_normals, surface.neighbours)
    return _WalkTables(e1, e2, gram_inv, edge_unit, out, slots, crease)


def _walk(
    surface: MeshSurface, at: MeshPoint, du: float, dv: float, beyond: float | None
) -> tuple[MeshPoint, bool]:
    """:func:`walk`; with ``beyond``, cut short that far past the first crease crossed (and
    whether one was): the step's direction in the face, then :func:`walk_faces` — from the
    interpolated normal (:func:`walk_from`), or from the blended one on a filleted mesh."""
    past = -1.0 if beyond is None else beyond
    if surface.fillet == 0:
        moved, face, b, ended, crossed = walk_from(surface, at.face, at.bary, du, dv, past)
    else:
        moved, face, b, ended, crossed = _walk_blended(surface, at, du, dv, past)
    if not moved:
        return at, False
    if not ended:
        raise ModelError("a walk on the mesh did not end (a degenerate mesh)")
    return _point(face, np.asarray(b)), crossed


def _walk_blended(
    surface: MeshSurface, at: MeshPoint, du: float, dv: float, beyond: float
) -> tuple[bool, int, tuple[float, float, float], bool, bool]:
    """:func:`walk_from` on a filleted mesh: the local frame's normal blended across creases."""
    t1, t2 = _tangents_at(surface, at)
    d3 = _in_face(surface.triangle(at.face), du * t1 + dv * t2)
    remaining = math.hypot(du, dv)
    norm = float(np.linalg.norm(d3))
    if remaining == 0.0 or norm == 0.0:
        return False, at.face, at.bary, True, False
    d = (float(d3[0]) / norm, float(d3[1]) / norm, float(d3[2]) / norm)
    return (
        True,
        *walk_faces(
            surface.walk_tables, surface.neighbours, at.face, d, at.bary, remaining, beyond
        ),
    )


def _walk_from_compiled(
    surface: MeshSurface,
    face: int,
    bary: tuple[float, float, float],
    du: float,
    dv: float,
    beyond: float,
) -> tuple[bool, int, tuple[float, float, float], bool, bool] | kernels.Declined:
    return _bindings.walk_from(surface, face, bary, du, dv, beyond, _POLAR)


@kernels.fast_path(_walk_from_compiled)
def walk_from(
    surface: MeshSurface,
    face: int,
    bary: tuple[float, float, float],
    du: float,
    dv: float,
    beyond: float,
) -> tuple[bool, int, tuple[float, float, float], bool, bool]:
    """A walk on a mesh without fillets, from its start: the step ``du t1 + dv t2`` in the
    local frame at ``(face, bary)`` projected onto the face (the frame's normal the corner
    normals interpolated, as :func:`frames_of_rows` has it, in plain floats summed in order:
    no BLAS call decides a last bit), then :func:`walk_faces`. Whether it moved at all (a
    null step does not), then :func:`walk_faces`' answer; compiled as ``_compiled.walk_from``."""
    v, c = surface.vertices, surface.corner_normals[face].tolist()
    tri = [v[i].tolist() for i in surface.faces[face].tolist()]
    b0, b1, b2 = bary
    big = [(b0 * c[0][j] + b1 * c[1][j]) + b2 * c[2][j] for j in range(3)]
    length = math.sqrt(_sum3([x * x for x in big]))
    n = [-x / length for x in big]
    ref = (1.0, 0.0, 0.0) if abs(n[2]) > _POLAR else (0.0, 0.0, 1.0)
    k = _sum3([ref[j] * n[j] for j in range(3)])
    m = [ref[j] - k * n[j] for j in range(3)]
    m_len = math.sqrt(_sum3([x * x for x in m]))
    t2 = [x / m_len for x in m]
    t1 = _cross3(n, t2)
    step = [du * t1[j] + dv * t2[j] for j in range(3)]
    fn = _cross3(
        [tri[1][j] - tri[0][j] for j in range(3)], [tri[2][j] - tri[0][j] for j in range(3)]
    )
    size = math.sqrt(_sum3([x * x for x in fn]))
    fn = [x / size for x in fn]
    k = _sum3([step[j] * fn[j] for j in range(3)])
    d3 = [step[j] - k * fn[j] for j in range(3)]
    # Not hypot: numba's and CPython's differ in a last bit.
    remaining = math.sqrt(du * du + dv * dv)
    norm = math.sqrt(_sum3([x * x for x in d3]))
    if remaining == 0.0 or norm == 0.0:
        return False, face, bary, True, False
    d = (d3[0] / norm, d3[1] / norm, d3[2] / norm)
    return (
        True,
        *walk_faces(surface.walk_tables, surface.neighbours, face, d, bary, remaining, beyond),
    )


def _sum3(x: list[float]) -> float:
    return (x[0] + x[1]) + x[2]


def _cross3(a: list[float], b: list[float]) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _walk_compiled(
    tables: _WalkTables,
    neighbours: IntArray,
    face: int,
    d_start: tuple[float, float, float],
    b_start: tuple[float, float, float],
    remaining: float,
    beyond: float,
) -> tuple[int, tuple[float, float, float], bool, bool] | kernels.Declined:
    return _bindings.walk_faces(tables, neighbours, face, d_start, b_start, remaining, beyond)


@kernels.fast_path(_walk_compiled)
def walk_faces(
    tables: _WalkTables,
    neighbours: IntArray,
    face: int,
    d_start: tuple[float, float, float],
    b_start: tuple[float, float, float],
    remaining: float,
    beyond: float,
) -> tuple[int, tuple[float, float, float], bool, bool]:
    """A walk's face-by-face part: from barycentric ``b_start`` in ``face``, ``remaining``
    metres along the unit direction ``d_start`` (in the face's plane), each edge crossed by
    unfolding the direction into the next face; with ``beyond`` ≥ 0, cut short that far past
    the first crease. The face and barycentric point it ends at (unnormalised), whether it
    ended (a walk that crosses more faces than a mesh can hold did not), and whether it crossed
    a crease. In plain floats from :func:`_walk_tables` (a walk may cross hundreds of small
    faces, and numpy's per-call cost on 3-vectors would dominate); compiled as
    ``_compiled.walk_faces``."""
    d = list(d_start)
    b = list(b_start)
    crossed = False
    entered = -1  # the edge (of the current face) the walk came in by
    for _ in range(4 * len(neighbours) + 8):
        e1, e2 = tables.e1[face].tolist(), tables.e2[face].tolist()
        (i11, i12), (i21, i22) = tables.gram_inv[face].tolist()
        r1 = d[0] * e1[0] + d[1] * e1[1] + d[2] * e1[2]
        r2 = d[0] * e2[0] + d[1] * e2[1] + d[2] * e2[2]
        s_, t_ = i11 * r1 + i12 * r2, i21 * r1 + i22 * r2
        rate = (-s_ - t_, s_, t_)
        # The walk leaves the face where a barycentric coordinate reaches 0: edge k is
        # opposite vertex (k + 2) % 3.
        s_exit, edge = math.inf, -1
        for i in range(3):
            if rate[i] < 0 and (i + 1) % 3 != entered:
                s_i = -b[i] / rate[i]
                if s_i < s_exit:
                    s_exit, edge = s_i, (i + 1) % 3
        if s_exit >= remaining:
            return face, _moved(b, remaining, rate), True, crossed
        b = [b[i] + s_exit * rate[i] for i in range(3)]
        remaining -= max(s_exit, 0.0)
        nxt = int(neighbours[face, edge])
        if nxt < 0:  # a boundary: the walk stops on it
            return face, (b[0], b[1], b[2]), True, crossed
        if beyond >= 0.0 and not crossed and bool(tables.crease[face, edge]):
            crossed = True
            remaining = min(remaining, beyond)
        # Unfold the direction about the shared edge: its component along the edge kept, the
        # part crossing the edge turned into the next face's plane.
        unit = tables.edge_unit[face, edge].tolist()
        out = tables.edge_out[face, edge].tolist()
        slot_a, slot_b = tables.slots[face, edge].tolist()
        k_next = next(k for k in range(3) if {k, (k + 1) % 3} == {slot_a, slot_b})
        into = tables.edge_out[nxt, k_next].tolist()
        along = d[0] * unit[0] + d[1] * unit[1] + d[2] * unit[2]
        across = d[0] * out[0] + d[1] * out[1] + d[2] * out[2]
        d = [along * unit[j] - across * into[j] for j in range(3)]
        size = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        d = [x / size for x in d]
        # On the shared edge the point has the same two barycentric weights in either face.
        wa, wb = b[edge], b[(edge + 1) % 3]
        total = wa + wb
        b = [0.0, 0.0, 0.0]
        b[slot_a], b[slot_b] = wa / total, wb / total
        face, entered = nxt, k_next
    return face, (b[0], b[1], b[2]), False, crossed


def _moved(
    b: list[float], s: float, rate: tuple[float, float, float]
) -> tuple[float, float, float]:
    """``b + s · rate``, as numpy's ``np.add(b, np.multiply(s, rate))`` has it."""
    return (b[0] + s * rate[0], b[1] + s * rate[1], b[2] + s * rate[2])


def _point(face: int, b: FloatArray) -> MeshPoint:
    b = np.clip(b, 0.0, None)
    b = b / b.sum()
    return MeshPoint(face, (float(b[0]), float(b[1]), float(b[2])))


@dataclass(frozen=True, eq=False)
class MeshObject:
    """A mesh as a grasp object's surface. A mesh has no global ``(u, v)``: its contacts are
    surface points (:class:`MeshContactSystem`), and the protocol's global-coordinate methods
    (``frame``, ``closest``) say so; a step in local coordinates is walked, never clamped.

    ``distance``, when given, answers :meth:`signed_distance` (the links' clearance, asked many
    times a step): a signed-distance grid's samples (:mod:`mansoc.domain.distance_grid`) —
    exact at its nodes near the surface, interpolated between them. Without it the exact query
    answers (trimesh's, ~0.3 ms a point).

    ``offset`` > 0 makes it the **virtual object** of a hand's moves (:meth:`inflated`): the
    surface grown by that clearance, whose signed distance is the mesh's less the offset —
    exact outside the mesh, where the links are."""

    mesh: MeshSurface
    distance: Callable[[FloatArray], FloatArray] | None = None
    offset: float = 0.0

    @property
    def shape_name(self) -> Literal["mesh"]:
        return "mesh"

    @property
    def parameters(self) -> dict[str, float]:
        return {"size": self.mesh.size, "faces": float(len(self.mesh.faces))}

    @property
    def kernel_shape(self) -> KernelShape | None:
        return None  # the compiled kernels know analytic shapes only: numpy serves a mesh

    @property
    def characteristic_radius(self) -> float:
        return self.mesh.torque_scale

    def frame(self, u: ArrayLike, v: ArrayLike) -> SurfaceFrame:
        raise ModelError("a mesh has no global (u, v): a contact on it is a surface point")

    def clamp(self, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray]:
        return np.asarray(u, dtype=float), np.asarray(v, dtype=float)

    def v_range(self) -> tuple[float, float]:
        return (-math.inf, math.inf)

    def signed_distance(self, points: ArrayLike) -> FloatArray:
        if self.distance is not None:
            d = self.distance(np.asarray(points, dtype=float))
        else:
            d = self.mesh.signed_distance(points)
        return d - self.offset if self.offset else d

    def closest(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        raise ModelError("a mesh has no global (u, v): use MeshSurface.closest for points")

    def inflated(self, clearance: float) -> MeshObject:
        if not (math.isfinite(clearance) and clearance >= 0):
            raise ModelError("a clearance must be a finite length, 0 or more")
        return MeshObject(self.mesh, self.distance, self.offset + clearance)


@dataclass(frozen=True, eq=False)
class MeshContactSystem(ContactSystem):
    """Contacts at surface points of a mesh; ``u``, ``v`` the local coordinates (module doc)."""

    points: tuple[MeshPoint, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.points) != len(self.u):
            raise ValueError("a mesh contact system needs one surface point per contact")
        if np.any(self.u != 0) or np.any(self.v != 0):
            raise ValueError("a mesh contact system's local coordinates are 0 at its points")

    @property
    def mesh(self) -> MeshSurface:
        surface = self.obj.surface
        assert isinstance(surface, MeshObject)
        return surface.mesh

    @property
    def sites(self) -> FloatArray:
        """The surface points (faces and barycentric coordinates): the local ``(u, v)`` are 0."""
        return np.array([c for at in self.points for c in (at.face, *at.bary)], dtype=float)

    def relocated(self, indices: ArrayLike, points: ArrayLike) -> MeshContactSystem:
        moved = list(self.points)
        idx = np.asarray(indices, dtype=np.intp).ravel()
        if idx.size:
            near = self.mesh.closest(np.asarray(points, dtype=float).reshape(-1, 3))
            for i, at in zip(idx.tolist(), near, strict=True):
                moved[i] = at
        return mesh_contacts(self.obj, moved)

    def subset(self, indices: ArrayLike) -> MeshContactSystem:
        return mesh_contacts(self.obj, [self.points[int(i)] for i in np.asarray(indices).ravel()])

    def moved(self, u: ArrayLike, v: ArrayLike) -> MeshContactSystem:
        """The system with each contact walked by its step ``(u_i, v_i)`` (m, local frame)."""
        du, dv = np.asarray(u, dtype=float), np.asarray(v, dtype=float)
        if du.shape != self.u.shape or dv.shape != self.v.shape:  # a scalar for every contact
            du, dv = np.broadcast_to(du, self.u.shape), np.broadcast_to(dv, self.v.shape)
        points = tuple(
            at if a == 0.0 and b == 0.0 else walk(self.mesh, at, float(a), float(b))
            for at, a, b in zip(self.points, du.tolist(), dv.tolist(), strict=True)
        )
        return mesh_contacts(self.obj, points)

    @cached_property
    def frame(self) -> SurfaceFrame:
        return frames_at(self.mesh, list(self.points))

    def crossings(self, i: int) -> list[ContactSystem]:
        """The system with contact ``i`` just across a crease: walked straight in each of
        :data:`CROSSING_DIRECTIONS` directions (from ``t1``, counter-clockwise), at most
        :data:`CROSSING_REACH` ρ, to :func:`crossing_depth` past the first crease it meets."""
        mesh = self.mesh
        depth = crossing_depth(mesh)
        out: list[ContactSystem] = []
        reach = CROSSING_REACH * mesh.torque_scale
        if mesh.crease_distance(mesh.point(self.points[i])) >= reach:
            return out  # no crease within a walk's reach
        for k in range(CROSSING_DIRECTIONS):
            angle = 2.0 * math.pi * k / CROSSING_DIRECTIONS
            du, dv = reach * math.cos(angle), reach * math.sin(angle)
            end = walk_across(mesh, self.points[i], du, dv, depth)
            if end is not None:
                points = list(self.points)
                points[i] = end
                out.append(mesh_contacts(self.obj, points))
        return out


def mesh_contacts(
    obj: GraspObject, points: list[MeshPoint] | tuple[MeshPoint, ...]
) -> MeshContactSystem:
    """A contact system at ``points`` on the mesh object ``obj``."""
    zeros = np.zeros(len(points))
    return MeshContactSystem(obj, zeros, zeros.copy(), tuple(points))


def mesh_object(
    mesh: MeshSurface,
    friction: float,
    distance: Callable[[FloatArray], FloatArray] | None = None,
) -> GraspObject:
    """The mesh as a grasp object: point contacts with friction ``friction``, ρ the mesh's;
    ``distance`` answers its signed distance (:class:`MeshObject`)."""
    return GraspObject(
        MeshObject(mesh, distance), PointContactWithFriction(friction), mesh.torque_scale
    )
