"""``mansoc proxy hand --sim mujoco``: the hand proxy's commands, executed in physics.

The same keys, commands, validation and replies as the kinematic hand proxy
(:class:`~mansoc.io.proxies.hand.HandProxy`, docs/bus.md), so the runtime cannot tell which it
talks to. ``object`` builds the scene (:class:`~mansoc.io.proxies.sim.world.SimWorld`): the
object (its ``mass`` and ``friction`` from the command, or the proxy's defaults; ``sim_friction``
overrides the friction the physics uses, to test a planner against a slipperier object than it
planned for) in its fixture at the world origin, the palm at the command's hand frame, the
fingers in the postures they had. ``open``/``preshape`` are joint-space moves; ``grasp`` sends
each finger to its site (hand frame → world) with its stiffness and grip ``force``. The fixture
lets the object go the first time a grasp commands a grip on at least two fingers that all
touch it: from then on the hand holds it. An ``object`` command that says where the object and
the hand sit on the arm (``arm``: ``T_W_O``, ``T_6_H``) makes the palm follow the arm: each arm
state sample's joints give the flange ``T_W_6`` (the PUMA 560's kinematics), and the palm goes
to ``T_W_O⁻¹ T_W_6 T_6_H`` — so an arm that lifts the hand lifts what it holds. The state (at
the proxy's rate, 500 Hz by default) carries what the simulated hand senses: joints, each
finger's contact (point, normal, force) and its joint-torque estimate, the object's pose and
twist, and the palm's pose.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import trimesh
import zenoh

from mansoc.domain.arm import Puma560
from mansoc.domain.geometry import Transform
from mansoc.domain.hand import HandModel
from mansoc.domain.mesh import MeshObject, MeshSurface
from mansoc.io.bus import BusConfig, decode, encode_finite
from mansoc.io.proxies.base import CommandError
from mansoc.io.proxies.finger import FingerTarget
from mansoc.io.proxies.hand import HandProxy
from mansoc.io.proxies.sim.convex import convex_parts
from mansoc.io.proxies.sim.mjcf import SimObject
from mansoc.io.proxies.sim.world import SimTarget, SimWorld

__all__ = ["SimHandProxy"]

STATE_HZ = 500.0
SETTLE_S = 0.1  # s of simulated time a first grip builds up before the fixture lets go


class SimHandProxy(HandProxy):
    """The Utah/MIT hand in MuJoCo (see the module doc)."""

    def __init__(
        self,
        config: BusConfig,
        model: HandModel | None = None,
        rate_hz: float = STATE_HZ,
        *,
        mass: float = 0.5,
        friction: float = 0.5,
        sim_friction: float | None = None,
        gravity: tuple[float, float, float] = (0.0, 0.0, -9.81),
    ) -> None:
        super().__init__(config, model, rate_hz)
        self.defaults = {"mass": mass, "friction": friction}
        self.sim_friction = sim_friction
        self.gravity = gravity
        self.world: SimWorld | None = None
        self._world_lock = threading.Lock()
        self._last_postures = {n: f.theta.copy() for n, f in self.fingers.items()}
        self._arm = Puma560()
        self._arm_q: np.ndarray | None = None
        self._on_arm: tuple[Transform, Transform] | None = None  # T_W_O, T_6_H

    def subscriptions(self) -> dict[str, Callable[[zenoh.Sample], None]]:
        return {self.keys.hw("arm", "state"): self._arm_state}

    def _arm_state(self, sample: zenoh.Sample) -> None:
        """An arm state sample: its joints, and the palm after them (a sample without six
        finite joints is ignored)."""
        try:
            q = np.asarray(decode(sample.payload)["q"], dtype=float)
        except (ValueError, TypeError, KeyError):
            return
        if q.shape == (6,) and all(math.isfinite(x) for x in q):
            self._arm_q = q
            self._follow()

    def _follow(self) -> None:
        """The palm to where the arm holds the hand (when told where the arm is)."""
        world, on_arm, q = self.world, self._on_arm, self._arm_q
        if world is None or on_arm is None or q is None:
            return
        object_in_world, hand_on_flange = on_arm
        flange = Transform.from_matrix(self._arm.fk(q))
        world.move_palm(object_in_world.inverse() @ flange @ hand_on_flange)

    def start_device(self) -> None:  # the scene starts with the first ``object``
        pass

    def stop_device(self) -> None:
        with self._world_lock:
            if self.world is not None:
                self.world.stop()

    # -- execution -------------------------------------------------------------------------------
    def execute(self, command: dict[str, Any]) -> dict[str, Any]:
        op = command["op"]
        if op == "object":
            return self._build(command)
        world = self.world
        if world is None and op in ("open", "preshape"):
            # No scene yet: the hand is in the air, its postures taken at once.
            self._last_postures.update(
                {n: np.asarray(q, dtype=float) for n, q in command["postures"].items()}
            )
            for name, theta in command["postures"].items():
                self.fingers[name].theta = np.asarray(theta, dtype=float)
                self.fingers[name].status = "converged"
            return {"fingers": [self.fingers[n].report() for n in command["postures"]]}
        if world is None:
            raise CommandError(f"{op}: no object yet (send op 'object' first)")
        t_o_h = world.t_o_h
        targets: dict[str, SimTarget] = {}
        gripping: list[str] = []
        if op in ("open", "preshape"):
            for name, theta in command["postures"].items():
                targets[name] = SimTarget(posture=np.asarray(theta, dtype=float))
        else:
            for name, t in command["targets"].items():
                targets[name] = _in_world(t, t_o_h)
                if t.force is not None and float(np.linalg.norm(t.force)) > 0:
                    gripping.append(name)
        for name, target in targets.items():
            world.command(name, target)
        deadline = time.monotonic() + command["timeout_s"]
        for name in targets:
            world.wait(name, max(0.0, deadline - time.monotonic()))
        for name in targets:
            world.give_up(name)
        sensed = {f["name"]: f for f in world.sensed()["fingers"]}
        if (
            not world.released
            and len(gripping) >= 2
            and all(sensed[n]["contact"] == "tip" for n in gripping)
        ):
            world.settle(SETTLE_S)  # the grip builds up while the fixture still holds
            world.release()
        return {"fingers": [_report(sensed[name]) for name in targets]}

    def _build(self, command: dict[str, Any]) -> dict[str, Any]:
        surface = command["surface"]
        friction = next(
            mu
            for mu in (self.sim_friction, command["friction"], self.defaults["friction"])
            if mu is not None
        )
        mass = float(command["mass"] or self.defaults["mass"])
        if isinstance(surface, MeshObject):
            obj = sim_mesh(surface.mesh, mass, float(friction))
        else:
            obj = SimObject(
                surface.shape_name,
                float(surface.parameters["radius"]),
                float(command["length"] or 0.3),
                mass,
                float(friction),
            )
        t_o_h: Transform = command["t_o_h"]
        with self._world_lock:
            if self.world is not None:
                self._last_postures = self.world.postures()
                self.world.stop()
            gravity = command.get("gravity") or self.gravity
            self.world = SimWorld(
                self.model, obj, t_o_h, gravity=gravity, postures=self._last_postures
            )
            self._on_arm = command.get("arm")
            self._follow()
            self.world.start()
        return {"object": surface.shape_name, "simulation": "mujoco"}

    def encode_state(self, state: dict[str, Any]) -> bytes:
        """The 500 Hz state at orjson's speed: its numbers are the simulation's, checked finite
        as they are taken (:class:`~mansoc.io.proxies.sim.world.SimulationDiverged`)."""
        return encode_finite(state)

    def sensed(self) -> dict[str, Any]:
        world = self.world
        if world is None:
            return {"fingers": [f.report() for f in self.fingers.values()], "object": None}
        state = world.sensed()
        return {
            "fingers": [_report(f) for f in state["fingers"]],
            "object": world.obj.shape,
            "simulation": "mujoco",
            "object_pose": state["object_pose"],
            "object_twist": state["object_twist"],
            "released": state["released"],
            "sim_time": state["sim_time"],
            "palm_pose": state["palm_pose"],
            "palm_follows_arm": self._on_arm is not None,
            "touch": {f["name"]: f["touch"] for f in state["fingers"]},
            "torque_residual_force": {
                f["name"]: f["torque_residual_force"] for f in state["fingers"]
            },
        }


def sim_mesh(mesh: MeshSurface, mass: float, friction: float) -> SimObject:
    """A mesh object for the physics: its convex parts (cached), and the inertia of the uniform
    solid of ``mass`` the mesh bounds, about its centre of mass."""
    solid = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    if not solid.is_watertight or not solid.volume > 0:
        raise CommandError("mesh: the physics needs a closed mesh (it has no inside otherwise)")
    i = solid.moment_inertia * (mass / float(solid.volume))  # about the centre of mass
    cx, cy, cz = (float(c) for c in solid.center_mass)
    return SimObject(
        "mesh",
        mass=mass,
        friction=friction,
        parts=convex_parts(mesh.vertices, mesh.faces),
        inertia=(
            float(i[0, 0]),
            float(i[1, 1]),
            float(i[2, 2]),
            float(i[0, 1]),
            float(i[0, 2]),
            float(i[1, 2]),
        ),
        center_of_mass=(cx, cy, cz),
    )


def _report(f: dict[str, Any]) -> dict[str, Any]:
    """A finger's report in the kinematic proxy's shape."""
    return {k: f[k] for k in ("name", "joints", "tip", "status", "contact", "tension", "error")}


def _in_world(t: FingerTarget, t_o_h: Transform) -> SimTarget:
    """A finger target in the hand frame, in the world (the object's starting frame)."""
    in_hand = SimTarget(
        site=t.site,
        stiffness=t.stiffness,
        force=np.zeros(3) if t.force is None else t.force,
        approach=t.approach,
        guarded=t.guarded,
        via=t.via,
        distal=t.distal,
    )
    return in_hand.moved(t_o_h)
