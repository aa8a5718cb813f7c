"""The Utah/MIT hand proxy: four finger controllers, guarded moves, contact sensed as tension.

Each finger runs its own controller thread at a fixed rate — the testbed's four 68020s — with
the Cartesian stiffness law of :mod:`mansoc.io.proxies.finger`. Moves are guarded against the
real object geometry, sent by the runtime with ``{"op": "object"}``. This module validates the
commands (an error reply for a bad one, never executed) and runs them on the fingers.

Commands: ``object`` (shape, radius and length, or a mesh's vertices and faces, hand_frame =
T_O_H; a mesh's clearance from its signed-distance grid, cached), ``grasp`` (per finger:
``site`` and ``distal`` in the hand frame, 3×3 ``stiffness`` in N/m, optional ``approach`` and
``standoff`` (the pre-grasp distance, default 3 cm),
``guarded``, ``timeout_s``), ``open`` (every finger, or those named in ``fingers``, back to a
nearly straight posture), ``preshape`` (``postures``: finger name → joint vector, joint-space
moves before a grasp), ``status``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mansoc.config import hand_model_path, load_hand_model
from mansoc.domain.approach import OPEN_POSTURE
from mansoc.domain.distance_grid_cache import clearance_grid
from mansoc.domain.geometry import Transform
from mansoc.domain.hand import HandModel
from mansoc.domain.mesh import MeshObject, MeshSurface
from mansoc.domain.objects import SHAPES, Surface, surface_from
from mansoc.errors import ModelError
from mansoc.io.bus import BusConfig
from mansoc.io.proxies.base import CommandError, Proxy, require
from mansoc.io.proxies.commands import (
    FingerCommand,
    GraspCommand,
    ObjectCommand,
    OpenCommand,
    PoseCommand,
    PreshapeCommand,
    StatusCommand,
    parse_command,
)
from mansoc.io.proxies.finger import (
    MAX_STIFFNESS,
    PREGRASP,
    FingerController,
    FingerTarget,
)

__all__ = ["FingerController", "FingerTarget", "HandProxy"]

FloatArray = NDArray[np.float64]
MAX_GRIP = 100.0  # N: the largest grip a finger is asked for


class HandProxy(Proxy):
    device = "hand"

    def __init__(
        self,
        config: BusConfig,
        model: HandModel | None = None,
        rate_hz: float = 50.0,
        control_hz: float = 200.0,
        time_scale: float = 1.0,
    ) -> None:
        super().__init__(config, rate_hz)
        self.model = model or load_hand_model(hand_model_path("utah_mit"))
        self._object: tuple[Surface, Transform] | None = None
        self.fingers = {
            spec.name: FingerController(spec, control_hz, lambda: self._object, time_scale)
            for spec in self.model.fingers
        }

    def start_device(self) -> None:
        for f in self.fingers.values():
            f.start()

    def stop_device(self) -> None:
        for f in self.fingers.values():
            f.stop()

    # -- validation ------------------------------------------------------------------------------
    def validate(self, command: dict[str, Any]) -> dict[str, Any]:
        """The command's shape (:mod:`mansoc.io.proxies.commands`), then what the shape cannot
        say: fingers this hand has, postures within their limits, sites inside the fingers'
        workspaces, symmetric bounded stiffness, a unit quaternion, a known shape."""
        cmd = parse_command("hand", command)
        if isinstance(cmd, StatusCommand):
            return {"op": "status"}
        if isinstance(cmd, OpenCommand):
            return {"op": "open", "timeout_s": cmd.timeout_s, "postures": self._opened(cmd)}
        if isinstance(cmd, PreshapeCommand):
            return {"op": "preshape", "timeout_s": cmd.timeout_s, "postures": self._postures(cmd)}
        if isinstance(cmd, ObjectCommand):
            return {
                "op": "object",
                "surface": self._surface(cmd),
                "t_o_h": _pose(cmd.hand_frame, "hand_frame"),
                "length": cmd.length,
                "mass": cmd.mass,
                "friction": cmd.friction,
                "gravity": None if cmd.gravity is None else tuple(cmd.gravity),
                "arm": None
                if cmd.arm is None
                else (
                    _pose(cmd.arm.object_in_world, "arm.object_in_world"),
                    _pose(cmd.arm.hand_on_flange, "arm.hand_on_flange"),
                ),
            }
        assert isinstance(cmd, GraspCommand)
        return {"op": "grasp", "targets": self._targets(cmd), "timeout_s": cmd.timeout_s}

    def _opened(self, cmd: OpenCommand) -> dict[str, FloatArray]:
        """Open: every digit named to a nearly straight posture, a joint-space move."""
        names = list(self.fingers) if cmd.fingers is None else cmd.fingers
        require(
            len(names) <= len(self.fingers)
            and all(n in self.fingers for n in names)
            and len(set(names)) == len(names),
            f"fingers must be distinct names among {', '.join(self.fingers)}",
        )
        return {name: OPEN_POSTURE.copy() for name in names}

    def _postures(self, cmd: PreshapeCommand) -> dict[str, FloatArray]:
        require(
            len(cmd.postures) <= len(self.fingers),
            f"postures must map 1 to {len(self.fingers)} finger names to joint vectors (rad)",
        )
        goals: dict[str, FloatArray] = {}
        for name, q in cmd.postures.items():
            require(name in self.fingers, f"postures: unknown finger {name!r}")
            model = self.model.finger(name).model
            theta = np.array(q)
            require(
                bool(np.all(theta >= model.joint_min - 1e-9))
                and bool(np.all(theta <= model.joint_max + 1e-9)),
                f"postures.{name} is outside the finger's joint limits",
            )
            goals[name] = model.clip(theta)
        return goals

    def _surface(self, cmd: ObjectCommand) -> Surface:
        if cmd.shape == "mesh":
            return mesh_surface(cmd)
        require(
            cmd.shape in SHAPES,
            f"shape must be one of {', '.join(map(repr, [*SHAPES, 'mesh']))}",
        )
        require(cmd.mesh is None, f"mesh: a {cmd.shape} has none (shape: mesh has)")
        require(cmd.radius is not None, f"radius: a {cmd.shape} needs one")
        assert cmd.radius is not None
        dims = {"radius": cmd.radius}
        if cmd.length is not None:
            dims["length"] = cmd.length
        try:
            return surface_from(cmd.shape, dims)
        except ModelError as exc:
            raise CommandError(str(exc)) from exc

    def _targets(self, cmd: GraspCommand) -> dict[str, FingerTarget]:
        require(
            len(cmd.fingers) <= len(self.fingers),
            f"fingers must be a list of 1 to {len(self.fingers)} finger commands",
        )
        targets: dict[str, FingerTarget] = {}
        for i, f in enumerate(cmd.fingers):
            where = f"fingers[{i}]"
            require(
                f.name in self.fingers, f"{where}.name must be one of {', '.join(self.fingers)}"
            )
            require(f.name not in targets, f"{where}: finger {f.name} commanded twice")
            targets[f.name] = self._target(f, where, cmd.guarded)
        return targets

    def _target(self, f: FingerCommand, where: str, guarded: bool) -> FingerTarget:
        site = np.array(f.site)
        require(float(np.linalg.norm(site)) < 1.0, f"{where}.site is beyond the hand's reach")
        distal = np.array(f.distal)
        require(float(np.linalg.norm(distal)) > 1e-6, f"{where}.distal must not be zero")
        k = np.array(f.stiffness)
        require(np.allclose(k, k.T, atol=1e-9), f"{where}.stiffness must be symmetric")
        eig = np.linalg.eigvalsh(k)
        require(
            eig.min() >= 0 and eig.max() <= MAX_STIFFNESS,
            f"{where}.stiffness eigenvalues must be within [0, {MAX_STIFFNESS:g}] N/m",
        )
        approach = None
        if f.approach is not None:
            a = np.array(f.approach)
            require(float(np.linalg.norm(a)) > 1e-6, f"{where}.approach must not be zero")
            approach = a / np.linalg.norm(a)
        spec = self.model.finger(f.name)
        if float(np.linalg.norm(spec.mount.inverse().apply(site))) > spec.model.reach + 1e-9:
            raise CommandError(f"{where}.site is outside finger {f.name}'s workspace")
        standoff = PREGRASP if f.standoff is None else f.standoff
        via = None if approach is None or standoff == 0 else site - standoff * approach
        force = None
        if f.force is not None:
            force = np.array(f.force)
            require(
                float(np.linalg.norm(force)) <= MAX_GRIP, f"{where}.force is over {MAX_GRIP:g} N"
            )
        return FingerTarget(
            site, distal / np.linalg.norm(distal), k, approach, guarded, via=via, force=force
        )

    # -- execution -------------------------------------------------------------------------------
    def execute(self, command: dict[str, Any]) -> dict[str, Any]:
        op = command["op"]
        if op == "object":
            surface, t_o_h = command["surface"], command["t_o_h"]
            self._object = (surface, t_o_h.inverse())  # kept as T_H_O
            return {"object": surface.shape_name}
        if op in ("open", "preshape"):
            # Joint-space moves, unguarded (preshape postures come checked clear of the object).
            targets = {
                name: self.fingers[name].joint_target(theta)
                for name, theta in command["postures"].items()
            }
        else:
            targets = command["targets"]
        for name, target in targets.items():
            self.fingers[name].command(target)
        deadline = time.monotonic() + command["timeout_s"]
        for name in targets:
            self.fingers[name].wait(max(0.0, deadline - time.monotonic()))
        for name in targets:
            self.fingers[name].give_up()
        return {"fingers": [self.fingers[name].report() for name in targets]}

    def sensed(self) -> dict[str, Any]:
        return {
            "fingers": [f.report() for f in self.fingers.values()],
            "object": None if self._object is None else self._object[0].shape_name,
        }


def mesh_surface(cmd: ObjectCommand) -> MeshObject:
    """A ``shape: mesh`` command's surface, its signed distance sampled from the clearance grid
    the planner uses (found in the shared cache, or built)."""
    require(cmd.mesh is not None, "mesh: shape mesh needs its vertices and faces")
    require(cmd.radius is None and cmd.length is None, "radius, length: a mesh has neither")
    assert cmd.mesh is not None
    faces = np.array(cmd.mesh.faces, dtype=np.int64)
    require(int(faces.max()) < len(cmd.mesh.vertices), "mesh.faces must index mesh.vertices")
    try:
        mesh = MeshSurface.from_arrays(np.array(cmd.mesh.vertices, dtype=float), faces)
    except ModelError as exc:
        raise CommandError(f"mesh: {exc}") from exc
    return MeshObject(mesh, clearance_grid(mesh).sample)


def _pose(pose: PoseCommand, where: str) -> Transform:
    quat = np.array(pose.quaternion_xyzw)
    norm = float(np.linalg.norm(quat))
    require(abs(norm - 1.0) < 1e-3, f"{where}.quaternion_xyzw must be a unit quaternion")
    return Transform.from_quaternion(quat / norm, pose.position)
