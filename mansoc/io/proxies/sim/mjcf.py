"""The MuJoCo model of a grasp scene, generated from the hand model and the experiment's object.

The world frame is the object frame O at the start (the object is placed at the origin). The
palm is a body of its own at the hand frame ``T_O_H``, welded to the mocap body ``arm`` — the
arm's hand frame — so the arm places the whole hand, and moves it with a velocity the contacts
see (a mocap body itself is moved by teleporting: a fingertip carried by it would slide over the
object without friction). The weld is stiff (a fraction of a millimetre under the grip's
reactions); the palm's weight is compensated, as the arm's servo does.
Each finger is a chain of four hinges on its mount ``T_H_F`` — abduction about ``z_F``, then
three flexion joints about ``−y_F`` (positive flexion curls toward ``+z_F``, as
:mod:`mansoc.domain.finger` defines it) — with each phalange a capsule of the hand body's link
radius from one axis to the next; the site ``<finger>_tip`` is the kinematic fingertip, the
distal capsule's end. So with the same joint angles MuJoCo's fingertips are where
:meth:`FingerModel.fk` puts them (tested). Joint ranges, torque limits (motors) and damping come
from the hand file; the object is a free body (its mass from the config, MuJoCo's inertia of the
uniform solid), held by a weld — the fixture it sits in — until the proxy releases it. The
links touch the object but not each other: the planner, like the kinematic proxy, does not model
collisions between fingers (the kinematic proxy's and the planner's fingers pass through one
another), so the physics does not add them. Contacts use elliptic friction cones with the
object's μ and no-slip iterations, so a grasp that holds in the paper's model holds here without
the soft-contact creep of MuJoCo's default solver.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np

from mansoc.domain.geometry import Transform
from mansoc.domain.hand import HandModel

__all__ = ["PALM_MASS", "SimObject", "scene_mjcf"]

PALM_MASS = 0.4  # kg: matters only to the weld that carries the hand


@dataclass(frozen=True)
class SimObject:
    """The object as physics needs it: shape, size (m), mass (kg), friction μ; a mesh's convex
    parts (each its hull's vertices, m, object frame: :mod:`~mansoc.io.proxies.sim.convex`)
    and its inertia about the centre of mass (``ixx iyy izz ixy ixz iyz``, kg m², of the
    uniform solid the whole mesh bounds, not of the overlapping parts)."""

    shape: str  # cylinder | sphere | mesh
    radius: float = 0.0
    length: float = 0.3
    mass: float = 0.5
    friction: float = 0.5
    parts: tuple[np.ndarray, ...] = ()
    inertia: tuple[float, float, float, float, float, float] | None = None
    center_of_mass: tuple[float, float, float] = (0.0, 0.0, 0.0)  # a mesh's, object frame

    def __post_init__(self) -> None:
        if self.shape not in ("cylinder", "sphere", "mesh"):
            raise ValueError(f"no simulated {self.shape}: cylinder, sphere or mesh")
        if self.shape == "mesh":
            if not self.parts or self.inertia is None:
                raise ValueError("a simulated mesh needs its convex parts and its inertia")
        elif min(self.radius, self.length) <= 0:
            raise ValueError("object size must be positive")
        if self.mass <= 0 or self.friction < 0:
            raise ValueError("object mass must be positive, friction non-negative")


def _num(values: Sequence[float] | np.ndarray) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _wxyz(t: Transform) -> str:
    x, y, z, w = t.quaternion_xyzw
    return _num((w, x, y, z))


def _finger(hand: HandModel, index: int) -> str:
    spec = hand.fingers[index]
    m, body, name = spec.model, hand.body, spec.name
    r = body.link_radius
    joint = 'damping="{d}" armature="0.0005" range="{lo} {hi}"'
    lo, hi = m.joint_min, m.joint_max
    parts = [
        f'<body name="{name}_base" pos="{_num(spec.mount.translation)}" '
        f'quat="{_wxyz(spec.mount)}">',
        f'<joint name="{name}_j0" axis="0 0 1" '
        + joint.format(d=body.joint_damping, lo=lo[0], hi=hi[0])
        + "/>",
        f'<geom name="{name}_knuckle" type="capsule" fromto="0 0 0 {m.abduction_offset:.9g} 0 0" '
        f'size="{r:.9g}" mass="0.005" contype="0" conaffinity="0"/>',
        f'<body name="{name}_l1" pos="{m.abduction_offset:.9g} 0 0">',
    ]
    closing = 2
    for k in range(3):
        length = float(m.links[k])
        parts.append(
            f'<joint name="{name}_j{k + 1}" axis="0 -1 0" '
            + joint.format(d=body.joint_damping, lo=lo[k + 1], hi=hi[k + 1])
            + "/>"
        )
        parts.append(
            f'<geom name="{name}_link{k + 1}" type="capsule" fromto="0 0 0 {length:.9g} 0 0" '
            f'size="{r:.9g}" mass="{body.link_mass[k]:.9g}" contype="2" conaffinity="0"/>'
        )
        if k < 2:
            parts.append(f'<body name="{name}_l{k + 2}" pos="{length:.9g} 0 0">')
            closing += 1
    parts.append(f'<site name="{name}_tip" pos="{float(m.links[2]):.9g} 0 0" size="0.002"/>')
    parts.append("</body>" * closing)
    return "".join(parts)


def scene_mjcf(
    hand: HandModel,
    obj: SimObject,
    t_o_h: Transform,
    *,
    gravity: Sequence[float] = (0.0, 0.0, -9.81),
    timestep: float = 0.001,
) -> str:
    """The MJCF text of the scene (see the module doc)."""
    look = 'contype="1" conaffinity="2" rgba="0.6 0.65 0.7 0.6"'
    assets = ""
    if obj.shape == "mesh":
        assets = (
            "<asset>"
            + "".join(
                f'<mesh name="object_{k}" vertex="{_num(np.asarray(part).ravel())}"/>'
                for k, part in enumerate(obj.parts)
            )
            + "</asset>"
        )
        body = (
            f'<inertial pos="{_num(obj.center_of_mass)}" mass="{obj.mass:.9g}" '
            f'fullinertia="{_num(obj.inertia or ())}"/>'
        )
        body += "".join(
            f'<geom name="object_{k}" type="mesh" mesh="object_{k}" {look}/>'
            for k in range(len(obj.parts))
        )
    else:
        if obj.shape == "cylinder":
            geom = f'type="cylinder" size="{obj.radius:.9g} {obj.length / 2:.9g}"'
        else:
            geom = f'type="sphere" size="{obj.radius:.9g}"'
        body = f'<geom name="object" {geom} mass="{obj.mass:.9g}" {look}/>'
    px, py, pz = (float(v) / 2 for v in hand.palm_size)
    fingers = "".join(_finger(hand, i) for i in range(len(hand.fingers)))
    motors = "".join(
        f'<motor name="{f.name}_m{k}" joint="{f.name}_j{k}" '
        f'ctrlrange="{-hand.body.joint_torque_max[k]:.9g} {hand.body.joint_torque_max[k]:.9g}"/>'
        for f in hand.fingers
        for k in range(4)
    )
    mu = f"{obj.friction:.9g} 0.005 0.0001"
    return f"""<mujoco model={quoteattr(f"mansoc {hand.name}")}>
<compiler angle="radian" autolimits="true"/>
<option timestep="{timestep:.9g}" gravity="{_num(gravity)}" cone="elliptic" impratio="10"
        noslip_iterations="20"/>
<default><geom condim="4" friction="{mu}" solref="0.004 1"/></default>
{assets}
<worldbody>
<body name="object"><freejoint name="object"/>
{body}</body>
<body name="arm" mocap="true" pos="{_num(t_o_h.translation)}" quat="{_wxyz(t_o_h)}"/>
<body name="palm" pos="{_num(t_o_h.translation)}" quat="{_wxyz(t_o_h)}" gravcomp="1">
<freejoint name="palm"/>
<geom name="palm" type="box" size="{px:.9g} {py:.9g} {pz:.9g}" pos="{px:.9g} 0 {-pz:.9g}"
      mass="{PALM_MASS:.9g}" contype="0" conaffinity="0" rgba="0.5 0.5 0.5 0.3"/>
{fingers}
</body>
</worldbody>
<equality><weld name="fixture" body1="object"/>
<weld name="arm" body1="palm" body2="arm" relpose="0 0 0 1 0 0 0" solref="0.002 1"
      solimp="0.95 0.99 0.001"/></equality>
<actuator>{motors}</actuator>
</mujoco>
"""
