"""What a simulated hand sensed over a run, folded into the summary's ``sensed`` block.

The MuJoCo hand's state samples (docs/bus.md) carry the object's pose, the palm's and each
finger's contact force. The object is followed in the hand — its pose in the palm's frame, so
that an arm that carries both moves neither — with displacements taken along the world's axes
(the palm's at the release). From the moment the fixture lets the object go,
:class:`SensedObject` keeps: how far the
object has drifted from where it was released (``object_drift_mm``, the largest over the run),
how far it has turned about its own axis as sensed (``object_rotation_deg``, unwrapped, signed,
at the end), how far it has sunk along gravity at worst (``height_loss_mm``), whether it was
dropped (more than 5 cm of height lost, or no finger touching it), and the largest
``|f_t| / (μ f_n)`` of any sensed contact force (``max_cone_ratio``: above 1 a contact slips).
A kinematic hand senses no object: the block is then null.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mansoc.domain.equilibrium import cone_ratio
from mansoc.domain.geometry import quaternion_matrix, turn_about_z

__all__ = ["DROP_M", "SensedObject"]

DROP_M = 0.05  # m of height lost: the object is dropped


@dataclass
class SensedObject:
    """The object as the hand sensed it, from the release on (see the module doc)."""

    friction: float
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    samples: int = 0
    drift: float = 0.0
    height_loss: float = 0.0
    turn: float = 0.0  # rad, unwrapped
    max_cone_ratio: float = 0.0
    dropped: bool = False
    _start: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    _last_angle: float = field(default=0.0, repr=False)
    _palm: np.ndarray | None = field(default=None, repr=False)  # its rotation at the release

    def update(self, state: dict[str, Any]) -> None:
        """One hand state sample."""
        pose = state.get("object_pose")
        if not state.get("released") or pose is None:
            return
        p = np.asarray(pose["position"], dtype=float)
        r = quaternion_matrix(pose["quaternion_xyzw"])
        palm = state.get("palm_pose")
        if palm is not None:  # in the hand: what the arm does to both is no drift
            if self._palm is None:
                self._palm = quaternion_matrix(palm["quaternion_xyzw"])
            rp = quaternion_matrix(palm["quaternion_xyzw"])
            p = self._palm @ (rp.T @ (p - np.asarray(palm["position"], dtype=float)))
            r = self._palm @ rp.T @ r
        if self._start is None:
            self._start = (p, r)
        p0, r0 = self._start
        self.samples += 1
        self.drift = max(self.drift, float(np.linalg.norm(p - p0)))
        down = np.asarray(self.gravity, dtype=float)
        down = down / (np.linalg.norm(down) or 1.0)
        self.height_loss = max(self.height_loss, float((p - p0) @ down))
        angle = turn_about_z(r0.T @ r)  # about the object's own axis, as the planner counts it
        step = math.remainder(angle - self._last_angle, 2 * math.pi)
        self.turn += step
        self._last_angle = angle
        touches = [t for t in (state.get("touch") or {}).values() if t is not None]
        if self.friction > 0:
            for t in touches:
                ratio = cone_ratio(t["force"], t["normal"], self.friction)
                if math.isfinite(ratio) and ratio > self.max_cone_ratio:
                    self.max_cone_ratio = ratio
        if self.height_loss > DROP_M or not touches:
            self.dropped = True

    def summary(self) -> dict[str, Any] | None:
        """The summary's ``sensed`` block (None: nothing was sensed of a released object)."""
        if self.samples == 0:
            return None
        return {
            "samples": self.samples,
            "object_drift_mm": 1e3 * self.drift,
            "object_rotation_deg": math.degrees(self.turn),
            "height_loss_mm": 1e3 * self.height_loss,
            "dropped": self.dropped,
            "max_cone_ratio": self.max_cone_ratio,
        }
