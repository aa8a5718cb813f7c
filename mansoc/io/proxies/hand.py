"""The Utah/MIT hand proxy: four finger controllers, guarded moves, contact sensed as tension.

Each finger runs its own controller thread at a fixed rate — the testbed's four 68020s — with
the Cartesian stiffness law of :mod:`mansoc.io.proxies.finger`. Moves are guarded against the
real object geometry, sent by the runtime with ``{"op": "object"}``. This module validates the
commands (an error reply for a bad one, never executed) and runs them on the fingers.

Commands: ``object`` (shape, radius, length, hand_frame = T_O_H), ``grasp`` (per finger:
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
from mansoc.domain.geometry import Transform
from mansoc.domain.hand import HandModel
from mansoc.domain.objects import SHAPES, Surface, surface_from
from mansoc.errors import ModelError
from mansoc.io.bus import BusConfig
from mansoc.io.proxies.base import CommandError, Proxy, finite_vector, require
from mansoc.io.proxies.finger import (
    MAX_STIFFNESS,
    PREGRASP,
    FingerController,
    FingerTarget,
)

__all__ = ["FingerController", "FingerTarget", "HandProxy"]

FloatArray = NDArray[np.float64]


class HandProxy(Proxy):
    device = "hand"

    def __init__(
        self,
        config: BusConfig,
        model: HandModel | None = None,
        rate_hz: float = 50.0,
        control_hz: float = 200.0,
    ) -> None:
        super().__init__(config, rate_hz)
        self.model = model or load_hand_model(hand_model_path("utah_mit"))
        self._object: tuple[Surface, Transform] | None = None
        self.fingers = {
            spec.name: FingerController(spec, control_hz, lambda: self._object)
            for spec in self.model.fingers
        }

    def start_device(self) -> None:
        for f in self.fingers.values():
            f.start()

    def stop_device(self) -> None:
        for f in self.fingers.values():
            f.stop()

    # -- validation ------------------------------------------------------------------------------
    def _pose(self, value: Any) -> Transform:
        require(isinstance(value, dict), "hand_frame must be {position, quaternion_xyzw}")
        pos = finite_vector(value.get("position"), 3, "hand_frame.position")
        quat = finite_vector(value.get("quaternion_xyzw"), 4, "hand_frame.quaternion_xyzw")
        norm = float(np.linalg.norm(quat))
        require(abs(norm - 1.0) < 1e-3, "hand_frame.quaternion_xyzw must be a unit quaternion")
        return Transform.from_quaternion(np.array(quat) / norm, pos)

    def _positive(self, value: Any, what: str, upper: float) -> float:
        require(
            isinstance(value, int | float) and not isinstance(value, bool),
            f"{what} must be a number",
        )
        v = float(value)
        require(np.isfinite(v) and 0 < v <= upper, f"{what} must be in (0, {upper}]")
        return v

    def validate(self, command: dict[str, Any]) -> dict[str, Any]:
        op = command["op"]
        allowed = {
            "status": {"op"},
            "open": {"op", "timeout_s", "fingers"},
            "preshape": {"op", "timeout_s", "postures"},
            "object": {"op", "shape", "radius", "length", "hand_frame"},
            "grasp": {"op", "fingers", "guarded", "timeout_s"},
        }
        require(op in allowed, f"unknown op {op!r} (the hand takes {', '.join(sorted(allowed))})")
        extra = set(command) - allowed[op]
        require(not extra, f"unknown fields: {', '.join(sorted(extra))}")
        timeout = self._positive(command.get("timeout_s", 5.0), "timeout_s", 30.0)
        if op == "status":
            return {"op": op, "timeout_s": timeout}
        if op == "open":
            return {"op": op, "timeout_s": timeout, "postures": self._opened(command)}
        if op == "preshape":
            return {"op": op, "timeout_s": timeout, "postures": self._postures(command)}
        if op == "object":
            return {
                "op": "object",
                "surface": self._surface(command),
                "t_o_h": self._pose(command.get("hand_frame")),
            }
        return {"op": "grasp", "targets": self._targets(command), "timeout_s": timeout}

    def _opened(self, command: dict[str, Any]) -> dict[str, FloatArray]:
        """Open: every digit named to a nearly straight posture, a joint-space move."""
        names = command.get("fingers", list(self.fingers))
        require(
            isinstance(names, list)
            and 0 < len(names) <= len(self.fingers)
            and all(isinstance(n, str) and n in self.fingers for n in names)
            and len(set(names)) == len(names),
            f"fingers must be distinct names among {', '.join(self.fingers)}",
        )
        return {name: OPEN_POSTURE.copy() for name in names}

    def _postures(self, command: dict[str, Any]) -> dict[str, FloatArray]:
        postures = command.get("postures")
        require(
            isinstance(postures, dict) and 0 < len(postures) <= len(self.fingers),
            f"postures must map 1 to {len(self.fingers)} finger names to joint vectors (rad)",
        )
        assert isinstance(postures, dict)
        goals: dict[str, FloatArray] = {}
        for name, q in postures.items():
            require(name in self.fingers, f"postures: unknown finger {name!r}")
            model = self.model.finger(name).model
            theta = np.array(finite_vector(q, 4, f"postures.{name}"))
            require(
                bool(np.all(theta >= model.joint_min - 1e-9))
                and bool(np.all(theta <= model.joint_max + 1e-9)),
                f"postures.{name} is outside the finger's joint limits",
            )
            goals[name] = model.clip(theta)
        return goals

    def _surface(self, command: dict[str, Any]) -> Surface:
        shape = command.get("shape")
        require(
            isinstance(shape, str) and shape in SHAPES,
            f"shape must be one of {', '.join(map(repr, SHAPES))}",
        )
        dims = {"radius": self._positive(command.get("radius"), "radius", 2.0)}
        if command.get("length") is not None:
            dims["length"] = self._positive(command.get("length"), "length", 10.0)
        try:
            return surface_from(str(shape), dims)
        except ModelError as exc:
            raise CommandError(str(exc)) from exc

    def _targets(self, command: dict[str, Any]) -> dict[str, FingerTarget]:
        fingers = command.get("fingers")
        require(
            isinstance(fingers, list) and 0 < len(fingers) <= len(self.fingers),
            f"fingers must be a list of 1 to {len(self.fingers)} finger commands",
        )
        assert isinstance(fingers, list)
        guarded = command.get("guarded", True)
        require(isinstance(guarded, bool), "guarded must be true or false")
        targets: dict[str, FingerTarget] = {}
        for i, f in enumerate(fingers):
            name, target = self._target(f, f"fingers[{i}]", bool(guarded))
            require(name not in targets, f"fingers[{i}]: finger {name} commanded twice")
            targets[name] = target
        return targets

    def _target(self, f: Any, where: str, guarded: bool) -> tuple[str, FingerTarget]:
        require(isinstance(f, dict), f"{where} must be an object")
        extra = set(f) - {"name", "site", "distal", "stiffness", "approach", "standoff"}
        require(not extra, f"{where}: unknown fields: {', '.join(sorted(extra))}")
        name = f.get("name")
        require(
            isinstance(name, str) and name in self.fingers,
            f"{where}.name must be one of {', '.join(self.fingers)}",
        )
        assert isinstance(name, str)
        site = np.array(finite_vector(f.get("site"), 3, f"{where}.site"))
        require(float(np.linalg.norm(site)) < 1.0, f"{where}.site is beyond the hand's reach")
        distal = np.array(finite_vector(f.get("distal", [1.0, 0.0, 0.0]), 3, f"{where}.distal"))
        require(float(np.linalg.norm(distal)) > 1e-6, f"{where}.distal must not be zero")
        k = self._stiffness(
            f.get("stiffness", [[200.0, 0, 0], [0, 200.0, 0], [0, 0, 200.0]]), where
        )
        approach = None
        if f.get("approach") is not None:
            a = np.array(finite_vector(f["approach"], 3, f"{where}.approach"))
            require(float(np.linalg.norm(a)) > 1e-6, f"{where}.approach must not be zero")
            approach = a / np.linalg.norm(a)
        spec = self.model.finger(name)
        local = spec.mount.inverse().apply(site)
        if float(np.linalg.norm(local)) > spec.model.reach + 1e-9:
            raise CommandError(f"{where}.site is outside finger {name}'s workspace")
        standoff = PREGRASP
        if f.get("standoff") is not None:
            standoff = f["standoff"]
            require(
                isinstance(standoff, (int, float))
                and not isinstance(standoff, bool)
                and 0.0 <= standoff <= 0.1,
                f"{where}.standoff must be a distance in [0, 0.1] m",
            )
            standoff = float(standoff)
        via = None if approach is None or standoff == 0 else site - standoff * approach
        return name, FingerTarget(
            site, distal / np.linalg.norm(distal), k, approach, guarded, via=via
        )

    def _stiffness(self, k_rows: Any, where: str) -> FloatArray:
        require(isinstance(k_rows, list) and len(k_rows) == 3, f"{where}.stiffness must be 3x3")
        k = np.array([finite_vector(row, 3, f"{where}.stiffness row") for row in k_rows])
        require(np.allclose(k, k.T, atol=1e-9), f"{where}.stiffness must be symmetric")
        eig = np.linalg.eigvalsh(k)
        require(
            eig.min() >= 0 and eig.max() <= MAX_STIFFNESS,
            f"{where}.stiffness eigenvalues must be within [0, {MAX_STIFFNESS:g}] N/m",
        )
        return k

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
