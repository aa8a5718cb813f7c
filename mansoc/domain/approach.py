"""How a finger comes at its planned contact: a pre-grasp posture out along the normal.

The hand opens to :data:`OPEN_POSTURE` (every digit nearly straight); each finger then moves in
joint space to the posture whose tip stands off its contact along the normal — the farthest of
:data:`STANDOFFS` that it reaches with every link clear of the object, along a path that never
touches it — and comes in along the normal from there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mansoc.domain.geometry import Transform, as_vector
from mansoc.domain.hand import Hand
from mansoc.domain.objects import Surface
from mansoc.domain.reach import links_clearance

__all__ = ["OPEN_POSTURE", "STANDOFFS", "Approach", "approach_posture"]

FloatArray = NDArray[np.float64]


OPEN_POSTURE = np.array([0.0, 0.0, 0.05, 0.05])
"""The hand's open posture: every digit nearly straight (not exactly: singular)."""

STANDOFFS = (0.03, 0.025, 0.02, 0.015, 0.01, 0.005)
"""Pre-grasp distances out along the contact normal (m), tried farthest first."""


@dataclass(frozen=True)
class Approach:
    """How a finger comes at its contact: a joint-space move from ``OPEN_POSTURE`` to
    ``posture``, whose tip is ``standoff`` metres out along the normal, then a Cartesian move
    in along the normal."""

    standoff: float
    posture: FloatArray


def approach_posture(
    hand: Hand,
    name: str,
    hand_frame: Transform,
    joints: ArrayLike,
    normal: ArrayLike,
    surface: Surface,
    *,
    clearance: float,
    samples: int = 24,
) -> Approach | None:
    """The farthest of :data:`STANDOFFS` from which finger ``name`` comes at its planned
    contact (``joints``; ``normal`` the contact's inward normal, the approach direction, in
    the object frame): the posture
    there reaches it (Newton steps from ``joints``) with every link and the tip at least
    ``clearance`` off ``surface``, and the straight joint-space path to it from the open
    posture never touches the surface. None when no standoff qualifies."""
    spec = hand.model.finger(name)
    model = spec.model
    q_site = np.asarray(joints, dtype=float)
    n = as_vector(normal)
    tip_o = hand.finger_points(name, hand_frame, q_site)[-1]
    to_finger = (hand_frame @ spec.mount).inverse()
    alphas = np.linspace(0.0, 1.0, samples)[:, None]
    for d in STANDOFFS:
        ik = model.refine(to_finger.apply(tip_o - d * n), q_site, steps=30)
        if not ik.converged:
            continue
        path = OPEN_POSTURE + alphas * (ik.joints - OPEN_POSTURE)
        pts = hand.finger_points_many([name] * samples, hand_frame, path)
        links = links_clearance(pts, surface)
        tips = surface.signed_distance(pts[:, -1, :])
        if links[-1] < clearance or tips[-1] < clearance:
            continue
        if (links <= 0).any() or (tips <= 0).any():
            continue
        return Approach(d, ik.joints)
    return None
