"""The 3-D scene of a run as foxglove-sdk messages (``/scene`` SceneUpdate, ``/tf`` transforms).

Drawn in the object frame ``object``: the object, each contact as a sphere with its unit normal
force as an arrow, its friction cone (apex at the contact, opening away from the surface, half
angle atan μ), and each finger as a line strip through its joints; the palm is drawn in the
``hand`` frame, which ``/tf`` places relative to ``object`` (and ``object`` in ``world``).
Under actuation, the Equilibrium Prerogative's grip forces are arrows scaled by their size
(``grip_forces``), and during a finger replacement the lifted finger is drawn amber with a label
naming it and the contacts that hold the object meanwhile (``regrasp``). A hand that senses the
object (the MuJoCo hand) adds what it sensed beside the plan: the object where it really is, in
its own frame ``object_sensed`` (placed in ``world``, the object's starting frame), drawn as a
wire outline, and each sensed contact force as a cyan arrow at the sensed contact point
(``sensed``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import foxglove.messages as fm
import numpy as np
from numpy.typing import ArrayLike

from mansoc.domain.mesh import MeshObject, MeshSurface
from mansoc.domain.objects import Surface
from mansoc.society.state import (
    ContactsState,
    EquilibriumState,
    FingersState,
    HandFrameState,
    RegraspState,
)

__all__ = ["SceneBuilder", "align_quaternion"]

_INFINITE_DRAW_LENGTH = 0.3
_CONE_HEIGHT = 0.02
_ARROW_LENGTH = 0.03
_FORCE_SCALE = 0.01  # m of arrow per newton of grip force


Vec = Sequence[float] | np.ndarray


# Unpacked, not through numpy: a scene is some hundred vectors, most of them lists already.
def _v(p: Vec) -> fm.Vector3:
    x, y, z = p
    return fm.Vector3(x=float(x), y=float(y), z=float(z))


def _pt(p: Vec) -> fm.Point3:
    x, y, z = p
    return fm.Point3(x=float(x), y=float(y), z=float(z))


def _q(xyzw: Vec) -> fm.Quaternion:
    x, y, z, w = xyzw
    return fm.Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))


def _align(axis: ArrayLike, direction: ArrayLike) -> fm.Quaternion:
    """The rotation taking ``axis`` onto ``direction``."""
    return _q(align_quaternion(axis, direction))


def align_quaternion(axis: ArrayLike, direction: ArrayLike) -> np.ndarray:
    """The unit quaternion (x, y, z, w) of the shortest rotation taking ``axis`` onto
    ``direction``."""
    a = [float(c) for c in np.asarray(axis, dtype=float)]
    d = [float(c) for c in np.asarray(direction, dtype=float)]
    return np.array(_aligned(a, d))


def _aligned(axis: Sequence[float], direction: Sequence[float]) -> tuple[float, ...]:
    # Plain floats: a scene has a few arrows and cones per contact and is drawn per write.
    ax, ay, az = axis
    dx, dy, dz = direction
    na, nd = math.sqrt(ax * ax + ay * ay + az * az), math.sqrt(dx * dx + dy * dy + dz * dz)
    ax, ay, az, dx, dy, dz = ax / na, ay / na, az / na, dx / nd, dy / nd, dz / nd
    dot = ax * dx + ay * dy + az * dz
    if dot < -1.0 + 1e-12:  # opposite: half a turn about any axis perpendicular to ``axis``
        px, py, pz = (0.0, 1.0, 0.0) if abs(ay) < 0.9 else (1.0, 0.0, 0.0)
        cx, cy, cz = ay * pz - az * py, az * px - ax * pz, ax * py - ay * px
        nc = math.sqrt(cx * cx + cy * cy + cz * cz)
        return (cx / nc, cy / nc, cz / nc, 0.0)
    # The half-way quaternion: (a × d, 1 + a·d), normalised.
    qx, qy, qz, qw = ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx, 1.0 + dot
    nq = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    return (qx / nq, qy / nq, qz / nq, qw / nq)


def _along(p: Sequence[float], n: Sequence[float], s: float) -> tuple[float, float, float]:
    """``p + s n``."""
    return (p[0] + s * n[0], p[1] + s * n[1], p[2] + s * n[2])


def _pose(position: Vec, orientation: fm.Quaternion | None = None) -> fm.Pose:
    return fm.Pose(position=_v(position), orientation=orientation or fm.Quaternion(w=1.0))


def _color(r: float, g: float, b: float, a: float = 1.0) -> fm.Color:
    return fm.Color(r=r, g=g, b=b, a=a)


def _cylinder(dims: dict[str, float], color: fm.Color) -> dict[str, Any]:
    d = 2 * dims["radius"]
    size = _v((d, d, dims.get("length", _INFINITE_DRAW_LENGTH)))
    prim = fm.CylinderPrimitive(
        pose=_pose((0, 0, 0)), size=size, bottom_scale=1.0, top_scale=1.0, color=color
    )
    return {"cylinders": [prim]}


def _sphere(dims: dict[str, float], color: fm.Color) -> dict[str, Any]:
    size = _v([2 * dims["radius"]] * 3)
    return {"spheres": [fm.SpherePrimitive(pose=_pose((0, 0, 0)), size=size, color=color)]}


def _mesh(mesh: MeshSurface, color: fm.Color) -> dict[str, Any]:
    """A mesh as one indexed triangle list (object frame)."""
    points = [fm.Point3(x=x, y=y, z=z) for x, y, z in mesh.vertices.tolist()]
    prim = fm.TriangleListPrimitive(
        pose=_pose((0, 0, 0)), points=points, color=color, indices=mesh.faces.ravel().tolist()
    )
    return {"triangles": [prim]}


_OBJECT_PRIMITIVES: dict[str, Callable[[dict[str, float], fm.Color], dict[str, Any]]] = {
    "cylinder": _cylinder,
    "sphere": _sphere,
}
"""How each shape is drawn, from its :attr:`~mansoc.domain.objects.Surface.parameters`."""


@dataclass(eq=False)
class SceneBuilder:
    """Builds one run's scene messages for its object, friction coefficient and palm size.

    Made per run (not a model): it remembers the entities it has drawn — the object once, the
    contacts until the ``contacts`` entry changes — and stamps them when they were drawn."""

    surface: Surface
    friction: float
    palm_size: tuple[float, float, float] | None = None
    drawn: dict[str, Any] = field(default_factory=dict, repr=False)

    def _timestamp(self, t_ns: int) -> fm.Timestamp:
        return fm.Timestamp(sec=t_ns // 1_000_000_000, nsec=t_ns % 1_000_000_000)

    def _primitives(self, color: fm.Color) -> dict[str, Any]:
        """The object's primitives: a mesh's own triangles, an analytic shape's model."""
        s = self.surface
        if isinstance(s, MeshObject):
            return _mesh(s.mesh, color)
        draw = _OBJECT_PRIMITIVES.get(s.shape_name)
        if draw is None:
            raise ValueError(f"no scene primitive for a {s.shape_name}")
        return draw(s.parameters, color)

    def object_entity(self, t_ns: int) -> fm.SceneEntity:
        primitives = self._primitives(_color(0.6, 0.65, 0.7, 0.45))
        return fm.SceneEntity(
            timestamp=self._timestamp(t_ns), frame_id="object", id="object", **primitives
        )

    def update(
        self,
        t_ns: int,
        contacts: ContactsState | None,
        fingers: FingersState | None,
        equilibrium: EquilibriumState | None = None,
        regrasp: RegraspState | None = None,
        sensed: dict[str, Any] | None = None,
    ) -> fm.SceneUpdate:
        ts = self._timestamp(t_ns)
        # The object never changes and the contacts seldom (the hand moves far more often):
        # their entities are built once, stamped when they were.
        if "object" not in self.drawn:
            self.drawn["object"] = self.object_entity(t_ns)
        entities = [self.drawn["object"]]
        if contacts is not None:
            made = self.drawn.get("contacts")
            if made is None or made[0] is not contacts:
                made = self.drawn["contacts"] = (
                    contacts,
                    _contact_entities(contacts, self.friction, ts),
                )
            entities.extend(made[1])
        if fingers is not None:
            lifting = regrasp.finger if regrasp is not None and regrasp.phase == "lift" else None
            entities.append(_finger_entity(fingers, lifting, ts))
        if equilibrium is not None and equilibrium.feasible and contacts is not None:
            entities.append(_grip_entity(equilibrium, contacts, ts))
        if regrasp is not None:
            entities.append(_regrasp_entity(regrasp, ts))
        if self.palm_size is not None:
            entities.append(_palm_entity(self.palm_size, ts))
        if sensed is not None and sensed.get("object_pose") is not None:
            entities.extend(self._sensed_entities(sensed, t_ns))
        return fm.SceneUpdate(entities=entities)

    def _sensed_entities(self, sensed: dict[str, Any], t_ns: int) -> list[fm.SceneEntity]:
        """The sensed object (its own frame) and the sensed contact forces (world frame)."""
        ts = self._timestamp(t_ns)
        # The body never changes shape (its pose is /tf's): built once, as the object is.
        body = self.drawn.get("object_sensed")
        if body is None:
            body = self.drawn["object_sensed"] = fm.SceneEntity(
                timestamp=ts,
                frame_id="object_sensed",
                id="object_sensed",
                **self._primitives(_color(0.1, 0.8, 0.9, 0.2)),
            )
        arrows = []
        for touch in (sensed.get("touch") or {}).values():
            if touch is None:
                continue
            force = np.asarray(touch["force"], dtype=float)
            size = float(np.linalg.norm(force))
            if size < 1e-9:
                continue
            length = _FORCE_SCALE * size
            at = np.asarray(touch["point"], dtype=float)
            arrows.append(
                fm.ArrowPrimitive(
                    pose=_pose(at - length * force / size, _align((1, 0, 0), force)),
                    shaft_length=0.8 * length,
                    shaft_diameter=0.0015,
                    head_length=0.2 * length,
                    head_diameter=0.004,
                    color=_color(0.1, 0.8, 0.9),
                )
            )
        forces = fm.SceneEntity(timestamp=ts, frame_id="world", id="sensed", arrows=arrows)
        return [body, forces]

    def transforms(
        self, t_ns: int, hand: HandFrameState | None, sensed: dict[str, Any] | None = None
    ) -> fm.FrameTransforms:
        ts = self._timestamp(t_ns)
        tfs = [_frame(ts, "world", "object", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))]
        if hand is not None:
            tfs.append(_frame(ts, "object", "hand", hand.position, hand.quaternion_xyzw))
        pose = None if sensed is None else sensed.get("object_pose")
        if pose is not None:
            tfs.append(
                _frame(ts, "world", "object_sensed", pose["position"], pose["quaternion_xyzw"])
            )
        return fm.FrameTransforms(transforms=tfs)


def _frame(
    ts: fm.Timestamp, parent: str, child: str, position: Vec, quaternion_xyzw: Vec
) -> fm.FrameTransform:
    return fm.FrameTransform(
        timestamp=ts,
        parent_frame_id=parent,
        child_frame_id=child,
        translation=_v(position),
        rotation=_q(quaternion_xyzw),
    )


def _contact_entities(
    contacts: ContactsState, friction: float, ts: fm.Timestamp
) -> list[fm.SceneEntity]:
    """Each contact's point, the unit normal force it applies and its friction cone."""
    spheres, arrows, cones = [], [], []
    for c in contacts.contacts:
        p, n = c.position, c.normal
        colour = _color(0.9, 0.5, 0.1) if c.fixed else _color(0.1, 0.6, 0.9)
        spheres.append(fm.SpherePrimitive(pose=_pose(p), size=_v([0.006] * 3), color=colour))
        # The unit normal force the contact applies, drawn outside the surface.
        arrows.append(
            fm.ArrowPrimitive(
                pose=_pose(_along(p, n, -_ARROW_LENGTH), _q(_aligned((1, 0, 0), n))),
                shaft_length=0.7 * _ARROW_LENGTH,
                shaft_diameter=0.002,
                head_length=0.3 * _ARROW_LENGTH,
                head_diameter=0.005,
                color=_color(0.85, 0.15, 0.15),
            )
        )
        # Cylinder z runs bottom (scale 0: the apex) to top; apex at p, opening along −n.
        width = 2 * friction * _CONE_HEIGHT
        cones.append(
            fm.CylinderPrimitive(
                pose=_pose(
                    _along(p, n, -0.5 * _CONE_HEIGHT), _q(_aligned((0, 0, 1), [-x for x in n]))
                ),
                size=_v((width, width, _CONE_HEIGHT)),
                bottom_scale=0.0,
                top_scale=1.0,
                color=_color(0.2, 0.8, 0.3, 0.35),
            )
        )
    return [
        fm.SceneEntity(
            timestamp=ts, frame_id="object", id="contacts", spheres=spheres, arrows=arrows
        ),
        fm.SceneEntity(timestamp=ts, frame_id="object", id="friction_cones", cylinders=cones),
    ]


def _finger_entity(fingers: FingersState, lifting: str | None, ts: fm.Timestamp) -> fm.SceneEntity:
    """Each finger's links and joints (red where it does not reach, amber while lifted)."""
    lines: list[fm.LinePrimitive] = []
    joints: list[fm.SpherePrimitive] = []
    for f in fingers.fingers:
        if f.points is None:
            continue
        colour = _color(0.3, 0.3, 0.35) if f.reachable else _color(0.9, 0.1, 0.1)
        if f.name == lifting:
            colour = _color(1.0, 0.7, 0.0)
        lines.append(
            fm.LinePrimitive(
                type=fm.LinePrimitiveLineType.LineStrip,
                pose=_pose((0, 0, 0)),
                thickness=0.006,
                points=[_pt(p) for p in f.points],
                color=colour,
            )
        )
        joints.extend(
            fm.SpherePrimitive(pose=_pose(p), size=_v([0.009] * 3), color=colour)
            for p in f.points[1:-1]
        )
    return fm.SceneEntity(
        timestamp=ts, frame_id="object", id="fingers", lines=lines, spheres=joints
    )


def _grip_entity(
    equilibrium: EquilibriumState, contacts: ContactsState, ts: fm.Timestamp
) -> fm.SceneEntity:
    """The equilibrium's grip forces, each drawn ending at its contact, pushing on it."""
    at = {c.name: np.array(c.position) for c in contacts.contacts}
    grips = []
    for grip in equilibrium.contacts:
        force = np.array(grip.force)
        size = float(np.linalg.norm(force))
        if grip.name not in at or size < 1e-9:
            continue
        length = _FORCE_SCALE * size
        grips.append(
            fm.ArrowPrimitive(
                pose=_pose(at[grip.name] - length * force / size, _align((1, 0, 0), force)),
                shaft_length=0.8 * length,
                shaft_diameter=0.002,
                head_length=0.2 * length,
                head_diameter=0.005,
                color=_color(0.6, 0.2, 0.8),
            )
        )
    return fm.SceneEntity(timestamp=ts, frame_id="object", id="grip_forces", arrows=grips)


def _regrasp_entity(regrasp: RegraspState, ts: fm.Timestamp) -> fm.SceneEntity:
    """What the regrasp agent is doing, as a label above the object."""
    text = (
        f"regrasp {regrasp.number}: {regrasp.finger} lifted, held by {', '.join(regrasp.held)}"
        if regrasp.phase == "lift"
        else f"regrasp {regrasp.number}: {regrasp.finger} placed again"
    )
    label = fm.TextPrimitive(
        pose=_pose((0.0, 0.0, 0.12)),
        billboard=True,
        font_size=14.0,
        scale_invariant=True,
        color=_color(1.0, 0.7, 0.0),
        text=text,
    )
    return fm.SceneEntity(timestamp=ts, frame_id="object", id="regrasp", texts=[label])


def _palm_entity(palm_size: tuple[float, float, float], ts: fm.Timestamp) -> fm.SceneEntity:
    length, width, thick = palm_size
    palm = fm.CubePrimitive(
        pose=_pose((length / 2 - 0.01, 0, -thick / 2)),
        size=_v((length, width, thick)),
        color=_color(0.5, 0.45, 0.4, 0.8),
    )
    return fm.SceneEntity(timestamp=ts, frame_id="hand", id="palm", cubes=[palm])
