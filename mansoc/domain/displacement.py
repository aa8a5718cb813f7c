"""The Displacement Prerogative's mathematics: finger joint rates for a commanded motion.

For a fingertip velocity ``v`` (finger base frame) the joint rates are
``θ̇ = J⁺ v + (I − J⁺ J) k ∇index(θ)``: the pseudo-inverse follows the contact, and the finger's
redundancy (its 1-D self-motion) is spent climbing the weighted manipulability index, toward
better conditioning. The gradient is taken by central differences of the exact weighted index.
:func:`follow_contact` is one control step of a finger: those rates toward the contact's new
place, then Newton steps onto it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mansoc.domain.finger import FingerModel, IKResult

__all__ = ["finger_rates", "follow_contact", "index_gradient"]

FloatArray = NDArray[np.float64]


def index_gradient(finger: FingerModel, theta: ArrayLike, h: float = 1e-6) -> FloatArray:
    """``∂ index / ∂θ`` (4,), central differences of the weighted index."""
    th = np.asarray(theta, dtype=float)
    steps = np.eye(4) * h
    plus = finger.weighted_index(th + steps)
    minus = finger.weighted_index(th - steps)
    return np.asarray((plus - minus) / (2 * h), dtype=float)


def finger_rates(
    finger: FingerModel, theta: ArrayLike, velocity: ArrayLike, null_gain: float = 0.0
) -> FloatArray:
    """Joint rates following fingertip ``velocity`` with null-space motion up the index."""
    th = np.asarray(theta, dtype=float)
    j = finger.jacobian(th)
    pinv = np.linalg.pinv(j)
    rates = pinv @ np.asarray(velocity, dtype=float)
    if null_gain:
        grad = index_gradient(finger, th)
        norm = float(np.linalg.norm(grad))
        if norm > 0:
            rates = rates + (np.eye(4) - pinv @ j) @ (null_gain * grad / norm)
    return np.asarray(rates, dtype=float)


def follow_contact(
    finger: FingerModel, theta: ArrayLike, target: ArrayLike, null_gain: float = 0.0
) -> IKResult:
    """One control step: joint rates toward fingertip ``target`` (finger base frame), with
    null-space motion up the index, then Newton steps onto the target."""
    th = np.asarray(theta, dtype=float)
    goal = np.asarray(target, dtype=float)
    th = finger.clip(th + finger_rates(finger, th, goal - finger.fk(th), null_gain))
    return finger.refine(goal, th, steps=12, tol=1e-8)
