"""Approaches for the paper's catalogue: where a hand starts, facing the object (docs/catalogue.md).

The paper's closing section proposes cataloguing "the portion of the object's surface which is
upstream of a solution", with "a tesselated sphere representing the object" to delineate the
approach vectors that have proved useful. An **approach** is a direction ``a`` on that sphere
(a vertex of a geodesic icosphere, :func:`approach_sphere`), from the object's centre toward
the hand, and a **roll** of the hand about it. For each, :func:`hand_placement` gives the
hand frame: the palm's grasping side (``z_H``) faces the object (``z_H = −a``), the fingers
(``x_H``) point along the reference direction turned by the roll about ``a``, and the hand
stands off so that its **grip centre** — the centroid of the fingertips at their nominal
postures (:func:`grip_centre`) — sits at the object's centre. Each contact starts at its
finger's best surface point near the nominal fingertip (:func:`start_points`). On the paper's
fig10 the approach −x at a roll of 90° is fig10's own hand orientation, the hand 9.3 mm from
where fig10 puts it.

The reference direction at roll 0 is the object's ``z`` axis projected onto the plane across
``a`` (its ``x`` axis where ``a`` is within ~25° of ``z``), and a positive roll turns ``x_H``
toward ``a × reference``. A placement whose palm is inside the object (an approach along an
infinite cylinder's axis, for one) is **blocked** (:func:`palm_clear`): nothing to condition.

Pure functions of arrays and the domain's frozen models; the sweep is in
:mod:`mansoc.experiment.catalogue`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import trimesh
from numpy.typing import NDArray

from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem
from mansoc.domain.hand import Hand
from mansoc.domain.mesh import MeshObject
from mansoc.domain.objects import Surface

__all__ = [
    "LEVELS",
    "approach_sphere",
    "grip_centre",
    "hand_placement",
    "nominal_tips",
    "palm_clear",
    "placed_contacts",
    "roll_angles",
    "start_points",
    "surface_points",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

LEVELS = (0, 1, 2, 3)
"""The icosphere's subdivision levels: 12, 42, 162 and 642 directions."""

_POLAR = 0.9  # |a · z| above this: the roll's reference is x instead of z
_PALM_GRID = 5  # points a side on the palm's grasping face checked against the object
_SEARCH = 11  # grid points a side round a nominal fingertip where its start is sought
_SEARCH_HALF = 0.075  # m: that grid's half-width


def approach_sphere(level: int) -> tuple[FloatArray, IntArray]:
    """The geodesic icosphere of subdivision ``level`` (0–3): its unit vertices ``(N, 3)``, the
    approach directions, in trimesh's order, and its faces ``(F, 3)`` (for drawing)."""
    if level not in LEVELS:
        raise ValueError(f"the icosphere's level must be one of {LEVELS}")
    ico = trimesh.creation.icosphere(subdivisions=level, radius=1.0)
    v = np.asarray(ico.vertices, dtype=float)
    v /= np.linalg.norm(v, axis=1)[:, None]
    return v, np.asarray(ico.faces, dtype=np.int64)


def roll_angles(count: int) -> FloatArray:
    """``count`` rolls evenly round the approach (rad), from 0."""
    if count < 1:
        raise ValueError("at least one roll")
    return np.array([2.0 * math.pi * k / count for k in range(count)])


def nominal_tips(hand: Hand, frame: Transform) -> FloatArray:
    """Each finger's fingertip ``(n, 3)`` at its nominal posture, in the object frame, with the
    hand at ``frame`` (the fingers in the hand model's order)."""
    names = hand.model.finger_names
    nominal = np.array([hand.model.finger(n).model.joint_nominal for n in names])
    return np.asarray(hand.finger_points_many(names, frame, nominal)[:, -1, :], dtype=float)


def surface_points(surface: Surface, points: FloatArray) -> FloatArray:
    """The surface's closest point to each of ``points`` ``(n, 3)`` (object frame)."""
    if isinstance(surface, MeshObject):
        mesh = surface.mesh
        return np.array([mesh.point(at) for at in mesh.closest(points)]).reshape(-1, 3)
    u, v = surface.closest(points)
    return np.asarray(surface.frame(u, v).p, dtype=float).reshape(-1, 3)


def start_points(hand: Hand, frame: Transform, surface: Surface) -> FloatArray:
    """Where each finger starts (the hand model's order, object frame): among the surface's
    closest points to a grid of :data:`_SEARCH` ³ points within :data:`_SEARCH_HALF` of the
    finger's nominal fingertip, the one its workspace model gives the highest weighted index
    (the first of the grid's order among equals; the nominal tip's own closest point where
    the finger reaches none)."""
    names = hand.model.finger_names
    tips = nominal_tips(hand, frame)
    axis = np.linspace(-_SEARCH_HALF, _SEARCH_HALF, _SEARCH)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    out = np.empty((len(names), 3))
    for k, name in enumerate(names):
        candidates = surface_points(surface, np.vstack([tips[k], tips[k] + grid]))
        to_finger = (frame @ hand.model.finger(name).mount).inverse()
        index = hand.workspaces[name].index_at(to_finger.apply(candidates))
        best = int(np.argmax(index))
        out[k] = candidates[best] if index[best] > 0 else candidates[0]
    return out


def placed_contacts(
    contacts: ContactSystem, fingers: Sequence[str | None], hand: Hand, frame: Transform
) -> ContactSystem:
    """``contacts`` moved to their fingers' :func:`start_points` with the hand at ``frame``
    (``fingers[i]``: contact ``i``'s finger; every contact has one)."""
    starts = start_points(hand, frame, contacts.obj.surface)
    names = hand.model.finger_names
    points = np.array([starts[names.index(str(f))] for f in fingers])
    return contacts.relocated(np.arange(len(points)), points)


def grip_centre(hand: Hand) -> FloatArray:
    """The centroid of the nominal fingertips in the hand frame."""
    return np.asarray(nominal_tips(hand, Transform.identity()).mean(axis=0), dtype=float)


def hand_placement(
    hand: Hand, direction: FloatArray, roll: float, centre: FloatArray | None = None
) -> Transform:
    """The hand frame of the approach ``direction`` (unit, object frame) rolled by ``roll``
    (rad): palm facing the object, the grip centre at ``centre`` (the object frame's origin,
    its centre of mass, by default)."""
    a = np.asarray(direction, dtype=float)
    a = a / float(np.linalg.norm(a))
    ref = np.array([1.0, 0.0, 0.0]) if abs(float(a[2])) > _POLAR else np.array([0.0, 0.0, 1.0])
    ref = ref - float(ref @ a) * a
    ref /= float(np.linalg.norm(ref))
    side = np.cross(a, ref)
    x_h = math.cos(roll) * ref + math.sin(roll) * side
    z_h = -a
    y_h = np.cross(z_h, x_h)
    rotation = np.column_stack([x_h, y_h, z_h])
    target = np.zeros(3) if centre is None else np.asarray(centre, dtype=float)
    return Transform(rotation, target - rotation @ grip_centre(hand))


def palm_clear(surface: Surface, hand: Hand, frame: Transform, clearance: float) -> bool:
    """Whether the palm stays ``clearance`` off the object: its grasping face (a grid of
    points) and its back's corners, by the surface's signed distance."""
    length, width, thick = (float(x) for x in hand.model.palm_size)
    xs = np.linspace(-0.01, length - 0.01, _PALM_GRID)  # as the scene draws the palm
    ys = np.linspace(-width / 2, width / 2, _PALM_GRID)
    face = np.array([[x, y, 0.0] for x in xs for y in ys])
    back = np.array([[x, y, -thick] for x in xs[[0, -1]] for y in ys[[0, -1]]])
    points = frame.apply(np.vstack([face, back]))
    return bool(np.all(surface.signed_distance(points) >= clearance))
