"""Triangle meshes as contact surfaces (docs/meshes.md).

A mesh has no global surface coordinates, so a contact on it lives at a **surface point**: a
face and barycentric coordinates on it (:class:`MeshPoint`). What the analytic shapes give as
functions of ``(u, v)`` a mesh gives at a surface point, in the **local tangent frame** there:

- the point ``p`` (on the flat face), and the **inward normal** ``n``: the face's corner
  normals interpolated with the barycentric coordinates and normalised — smooth across edges,
  so the contact wrenches have derivatives and the Object Prerogative's gradient means
  something. A corner's normal is the angle-weighted mean of the normals of the faces round
  its vertex that lie within the **crease angle** (:data:`CREASE_DEG`) of its own face: a
  smooth surface's facets blend, a sharp feature (a box's edge, a cylinder's rim) stays sharp;
- the tangents: ``t2`` is the object's ``z`` axis projected onto the tangent plane (its ``x``
  axis where the normal is within ~25° of ``z``), ``t1 = n × t2``: on the side of a mesh
  cylinder this is the analytic cylinder's frame, ``t1`` along ``u`` and ``t2`` along ``v``;
- ``∂/∂u`` and ``∂/∂v``: the derivatives along the face-plane motion of a step ``du t1 + dv
  t2`` projected onto the face — ``∂p`` the projected tangent itself, ``∂n`` from the
  interpolation, exact (:func:`frame_at`).

A step of ``(du, dv)`` moves a contact by :func:`walk`: the straightest geodesic — along the
face in the projected direction, across each edge it meets into the next face, the direction
unfolded about the shared edge (its component along the edge kept, the rest turned into the
new face's plane), until the step's length is used up. A walk stops at a boundary edge of a
mesh that is not closed. A contact walks over a sharp edge like any other, but its normal
jumps there from one side's to the other's: the wrenches have no derivative across a crease,
and the Object Prerogative's gradient, taken on one side, does not see the other
(docs/meshes.md).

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
    "frame_at",
    "frames_at",
    "mesh_contacts",
    "mesh_object",
    "walk",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_POLAR = 0.9  # |n · z| above this: the tangents are referred to x instead of z
CREASE_DEG = 45.0  # faces meeting at more than this are a sharp feature: normals not blended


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
    _mesh: trimesh.Trimesh = field(repr=False)

    @classmethod
    def from_arrays(
        cls, vertices: ArrayLike, faces: ArrayLike, torque_scale: float | None = None
    ) -> MeshSurface:
        """A surface of ``vertices`` ``(V, 3)`` (m, object frame) and ``faces`` ``(F, 3)``
        (counter-clockwise seen from outside); ``torque_scale`` ρ by default half the smallest
        extent of the oriented bounding box (a cylinder's or a sphere's radius)."""
        v = np.asarray(vertices, dtype=float)
        f = np.asarray(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise ModelError("a mesh needs vertices (V, 3) and at least one face (F, 3)")
        if not np.isfinite(v).all():
            raise ModelError("a mesh's vertices must be finite")
        if f.min() < 0 or f.max() >= len(v):
            raise ModelError("a mesh's faces must index its vertices")
        mesh = trimesh.Trimesh(v, f, process=False, validate=False)
        if torque_scale is None:
            torque_scale = 0.5 * float(np.min(mesh.bounding_box_oriented.primitive.extents))
        if not (math.isfinite(torque_scale) and torque_scale > 0):
            raise ModelError("a mesh's torque scale must be a positive finite number")
        face_normals = np.asarray(mesh.face_normals, dtype=float)
        corners = _corner_normals(
            f, face_normals, np.asarray(mesh.face_angles, dtype=float), len(v)
        )
        return cls(
            v,
            f,
            corners,
            face_normals,
            _neighbours(f),
            float(torque_scale),
            bool(mesh.is_watertight),
            mesh,
        )

    @property
    def size(self) -> float:
        """The bounding box's diagonal (m): the scale of the mesh's tolerances."""
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        return float(np.linalg.norm(hi - lo))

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
    with ``N = Σ b_i N_i``; along an in-plane motion ``d`` the coordinates change by ``ḃ``, and
    ``∂n = −(I − n̂ n̂ᵀ) Σ ḃ_i N_i / |N|``; the tangents' derivatives follow from ``n``'s."""
    tri = surface.triangle(at.face)
    b = np.asarray(at.bary, dtype=float)
    normals = surface.corner_normals[at.face]
    outward, length = _outward(surface, at)
    n = -outward
    ref = _reference(n)
    t1, t2 = _tangents(n, ref)
    p_u, p_v = _in_face(tri, t1), _in_face(tri, t2)

    def dn(d: FloatArray) -> FloatArray:
        rate = _bary_rate(tri, d) @ normals
        return np.asarray(-(rate - (rate @ outward) * outward) / length, dtype=float)

    def dt(n_d: FloatArray) -> tuple[FloatArray, FloatArray]:
        # t2 = m/|m| with m = ref − (ref·n) n; t1 = n × t2.
        m = ref - (ref @ n) * n
        m_d = -(ref @ n_d) * n - (ref @ n) * n_d
        t2_d = (m_d - (m_d @ t2) * t2) / float(np.linalg.norm(m))
        return cross(n_d, t2) + cross(n, t2_d), t2_d

    n_u, n_v = dn(p_u), dn(p_v)
    (t1_u, t2_u), (t1_v, t2_v) = dt(n_u), dt(n_v)
    return SurfaceFrame(b @ tri, n, t1, t2, p_u, p_v, n_u, n_v, t1_u, t1_v, t2_u, t2_v)


def _outward(surface: MeshSurface, at: MeshPoint) -> tuple[FloatArray, float]:
    """The interpolated outward normal at ``at``, unit, and the length ``|N|`` it had."""
    big_n = np.asarray(at.bary, dtype=float) @ surface.corner_normals[at.face]
    length = float(np.linalg.norm(big_n))
    if not length > 0:
        raise ModelError(f"face {at.face}: its corner normals cancel (a degenerate mesh)")
    return big_n / length, length


def _tangents_at(surface: MeshSurface, at: MeshPoint) -> tuple[FloatArray, FloatArray]:
    """``t1``, ``t2`` at ``at`` (:func:`frame_at`'s, without the derivatives)."""
    n = -_outward(surface, at)[0]
    return _tangents(n, _reference(n))


def frames_at(surface: MeshSurface, points: list[MeshPoint]) -> SurfaceFrame:
    """:func:`frame_at` of each of ``points``, stacked: fields ``(k, 3)``, as a contact
    system's frame."""
    frames = [frame_at(surface, at) for at in points]
    names = SurfaceFrame.__dataclass_fields__
    return SurfaceFrame(
        **{name: np.array([getattr(f, name) for f in frames]).reshape(-1, 3) for name in names}
    )


def walk(surface: MeshSurface, at: MeshPoint, du: float, dv: float) -> MeshPoint:
    """The surface point a step ``du t1 + dv t2`` (m, the local frame at ``at``) reaches along
    the straightest geodesic (module doc)."""
    t1, t2 = _tangents_at(surface, at)
    face = at.face
    b = np.asarray(at.bary, dtype=float)
    d = _in_face(surface.triangle(face), du * t1 + dv * t2)
    remaining = float(np.linalg.norm(np.array([du, dv])))
    norm = float(np.linalg.norm(d))
    if remaining == 0.0 or norm == 0.0:
        return at
    d = d / norm
    entered = -1  # the edge (of the current face) the walk came in by
    for _ in range(4 * len(surface.faces) + 8):
        tri = surface.triangle(face)
        rate = _bary_rate(tri, d)
        # The walk leaves the face where a barycentric coordinate reaches 0: edge k is
        # opposite vertex (k + 2) % 3.
        exits = [
            (-b[i] / rate[i], (i + 1) % 3)
            for i in range(3)
            if rate[i] < 0 and (i + 1) % 3 != entered
        ]
        s_exit, edge = min(exits, default=(math.inf, -1))
        if s_exit >= remaining:
            b = b + remaining * rate
            return _point(face, b)
        b = b + s_exit * rate
        remaining -= max(s_exit, 0.0)
        nxt = int(surface.neighbours[face, edge])
        if nxt < 0:  # a boundary: the walk stops on it
            return _point(face, b)
        a_i, b_i = surface.faces[face, edge], surface.faces[face, (edge + 1) % 3]
        x = b @ tri
        d = _unfold(surface, face, nxt, int(a_i), int(b_i), d)
        face = nxt
        b = np.asarray(_bary_of(surface.triangle(face), x), dtype=float)
        entered = _edge_index(surface.faces[face], int(a_i), int(b_i))
    raise ModelError("a walk on the mesh did not end (a degenerate mesh)")


def _point(face: int, b: FloatArray) -> MeshPoint:
    b = np.clip(b, 0.0, None)
    b = b / b.sum()
    return MeshPoint(face, (float(b[0]), float(b[1]), float(b[2])))


def _edge_index(tri: IntArray, a: int, b: int) -> int:
    for k in range(3):
        if {int(tri[k]), int(tri[(k + 1) % 3])} == {a, b}:
            return k
    raise ModelError("neighbouring faces do not share an edge (a broken mesh)")


def _unfold(surface: MeshSurface, face: int, nxt: int, a: int, b: int, d: FloatArray) -> FloatArray:
    """The walking direction ``d`` carried from ``face`` into ``nxt`` across edge ``a``–``b``:
    its component along the edge kept, the rest turned about the edge into ``nxt``'s plane."""
    edge = surface.vertices[b] - surface.vertices[a]
    edge = edge / np.linalg.norm(edge)
    along = float(d @ edge)
    n1, n2 = surface.face_normals[face], surface.face_normals[nxt]
    # In each face's plane, the unit direction across the edge, away from it into nxt.
    out1 = cross(edge, n1)
    if out1 @ (d - along * edge) < 0:
        out1 = -out1
    out2 = cross(edge, n2)
    # ``out2`` must point from the edge into nxt: away from nxt's third vertex's opposite side.
    third = next(int(v) for v in surface.faces[nxt] if int(v) not in (a, b))
    if out2 @ (surface.vertices[third] - surface.vertices[a]) < 0:
        out2 = -out2
    across = float(d @ out1)
    new = along * edge + across * out2
    return np.asarray(new / np.linalg.norm(new), dtype=float)


@dataclass(frozen=True, eq=False)
class MeshObject:
    """A mesh as a grasp object's surface. A mesh has no global ``(u, v)``: its contacts are
    surface points (:class:`MeshContactSystem`), and the protocol's global-coordinate methods
    (``frame``, ``closest``) say so; a step in local coordinates is walked, never clamped.

    ``distance``, when given, answers :meth:`signed_distance` (the links' clearance, asked many
    times a step): a signed-distance grid's samples (:mod:`mansoc.domain.distance_grid`) —
    exact at its nodes near the surface, interpolated between them. Without it the exact query
    answers (trimesh's, ~0.3 ms a point)."""

    mesh: MeshSurface
    distance: Callable[[FloatArray], FloatArray] | None = None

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
            return self.distance(np.asarray(points, dtype=float))
        return self.mesh.signed_distance(points)

    def closest(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        raise ModelError("a mesh has no global (u, v): use MeshSurface.closest for points")

    def inflated(self, clearance: float) -> MeshObject:
        raise ModelError("a mesh's virtual object (inflated by a clearance) is not built yet")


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

    def moved(self, u: ArrayLike, v: ArrayLike) -> MeshContactSystem:
        """The system with each contact walked by its step ``(u_i, v_i)`` (m, local frame)."""
        du = np.broadcast_to(np.asarray(u, dtype=float), self.u.shape)
        dv = np.broadcast_to(np.asarray(v, dtype=float), self.v.shape)
        points = tuple(
            at if a == 0.0 and b == 0.0 else walk(self.mesh, at, float(a), float(b))
            for at, a, b in zip(self.points, du.tolist(), dv.tolist(), strict=True)
        )
        return mesh_contacts(self.obj, points)

    @cached_property
    def frame(self) -> SurfaceFrame:
        return frames_at(self.mesh, list(self.points))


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
