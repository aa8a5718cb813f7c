"""The Displacement Prerogative's mathematics: finger joint rates for a commanded motion.

For a fingertip velocity ``v`` (finger base frame) the joint rates are
``θ̇ = J⁺ v + (I − J⁺ J) k ∇index(θ)``: the pseudo-inverse follows the contact, and the finger's
redundancy (its 1-D self-motion) is spent climbing the weighted manipulability index, toward
better conditioning. ``J⁺`` is the damped least-squares inverse (λ = 1e-10, as in the Newton
steps), and the gradient is taken by central differences of the weighted index.
:func:`follow_contact` is one control step of a finger: those rates toward the contact's new
place, then Newton steps onto it. :func:`hand_step` is the Displacement Prerogative's whole
control step for a hand: every finger's step toward where its contact has gone, with what is
reported of each finger at its new posture (within its ranges, its joint-limit weight, its
weighted index, its joint points), in one compiled pass where the kernels are in use.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mansoc.domain import _bindings, kernel_args, kernels
from mansoc.domain.finger import FingerModel, IKResult
from mansoc.domain.geometry import Transform

if TYPE_CHECKING:
    from mansoc.domain.hand import Hand

__all__ = [
    "HandStep",
    "finger_rates",
    "follow_contact",
    "follow_contacts",
    "hand_step",
    "index_gradient",
]

FloatArray = NDArray[np.float64]

_DAMPING = 1e-10 * np.eye(3)
_GRADIENT_STEP = 1e-6  # rad, the index gradient's central differences
_NEWTON_STEPS = 12
_NEWTON_TOL = 1e-8  # m
# An index gradient this small is round-off (at a joint limit W = 0 it is ~1e-40): its
# direction means nothing, so the self-motion stays still rather than step a full gain along it.
_FLAT_GRADIENT = 1e-12
_LIMIT_TOL = 1e-9  # rad, FingerModel.within_limits's


def index_gradient(finger: FingerModel, theta: ArrayLike, h: float = _GRADIENT_STEP) -> FloatArray:
    """``∂ index / ∂θ`` ``(..., 4)``, central differences of the weighted index.

    Only the gradient's direction is used, so the index is taken here as ``W³ √det(J Jᵀ)``:
    equal to :meth:`FingerModel.weighted_index`'s ``W³ Π σ_i`` but without its SVD, which would
    be most of a control cycle. The two differ by round-off, which matters only at a singular
    posture, where the difference is ~1e-12 against indices of ~1e-3.
    """
    th = np.asarray(theta, dtype=float)[..., None, :]
    steps = np.concatenate([np.eye(4), -np.eye(4)]) * h
    shifted = th + steps  # one batch: the four + then the four − steps
    j = finger.jacobian(shifted)
    gram = np.maximum(np.linalg.det(j @ np.swapaxes(j, -1, -2)), 0.0)
    index = finger.joint_limit_weight(shifted) ** 3 * np.sqrt(gram)
    return np.asarray((index[..., :4] - index[..., 4:]) / (2 * h), dtype=float)


def _rates(
    finger: FingerModel, theta: FloatArray, j: FloatArray, velocity: FloatArray, null_gain: float
) -> FloatArray:
    # J⁺ = Jᵀ (J Jᵀ + λI)⁻¹, damped as in the Newton steps: bounded near singular postures.
    jt = np.swapaxes(j, -1, -2)
    pinv = np.swapaxes(np.linalg.solve(j @ jt + _DAMPING, j), -1, -2)
    rates = (pinv @ velocity[..., None])[..., 0]
    if null_gain:
        grad = index_gradient(finger, theta)
        norm = np.linalg.norm(grad, axis=-1, keepdims=True)
        flat = norm <= _FLAT_GRADIENT
        climb = np.divide(null_gain * grad, norm, out=np.zeros_like(grad), where=~flat)
        # (I − J⁺J) climb, as climb − J⁺ (J climb): two mat-vecs instead of a 4 × 4 product.
        rates = rates + climb - (pinv @ (j @ climb[..., None]))[..., 0]
    return np.asarray(rates, dtype=float)


def finger_rates(
    finger: FingerModel, theta: ArrayLike, velocity: ArrayLike, null_gain: float = 0.0
) -> FloatArray:
    """Joint rates ``(..., 4)`` following fingertip ``velocity`` ``(..., 3)`` with null-space
    motion up the index (at most ``null_gain`` rad)."""
    th = np.asarray(theta, dtype=float)
    v = np.asarray(velocity, dtype=float)
    return _rates(finger, th, finger.jacobian(th), v, null_gain)


@functools.lru_cache(maxsize=16)
def _finger_arrays(finger: FingerModel) -> kernel_args.FingerArrays:
    return kernel_args.FingerArrays.of(finger)


def _follow_compiled(
    finger: FingerModel, thetas: ArrayLike, targets: ArrayLike, null_gain: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    return _bindings.follow_contacts(
        np.asarray(thetas, dtype=float).reshape(-1, 4),
        np.asarray(targets, dtype=float).reshape(-1, 3),
        _finger_arrays(finger),
        null_gain=null_gain,
        h=_GRADIENT_STEP,
        flat=_FLAT_GRADIENT,
        steps=_NEWTON_STEPS,
        tol=_NEWTON_TOL,
    )


@kernels.fast_path(_follow_compiled)
def follow_contacts(
    finger: FingerModel, thetas: ArrayLike, targets: ArrayLike, null_gain: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """One control step of ``N`` fingers of the same kinematics at once: joint rates toward
    fingertip ``targets`` ``(N, 3)`` (finger base frames) from ``thetas`` ``(N, 4)``, then
    Newton steps onto them. Returns the joints ``(N, 4)`` and residuals ``(N,)``."""
    th = np.asarray(thetas, dtype=float).reshape(-1, 4)
    goal = np.asarray(targets, dtype=float).reshape(-1, 3)
    tip, j = finger.tip_and_jacobian_many(th)
    th = finger.clip(th + _rates(finger, th, j, goal - tip, null_gain))
    return finger.refine_many(goal, th, steps=_NEWTON_STEPS, tol=_NEWTON_TOL)


def follow_contact(
    finger: FingerModel, theta: ArrayLike, target: ArrayLike, null_gain: float = 0.0
) -> IKResult:
    """:func:`follow_contacts` for one finger."""
    joints, residual = follow_contacts(finger, theta, target, null_gain)
    r = float(residual[0])
    return IKResult(joints[0], r, r < 1e-6)


@dataclass(frozen=True, eq=False)
class HandStep:
    """One control step of a hand's fingers (:func:`hand_step`), row ``n`` for finger ``n``:
    joints ``(S, 4)``, Newton residuals (m), within the joint ranges, joint-limit weights
    ``W``, weighted indices ``W³ Π σ_i`` ``(S,)`` and joint points ``(S, 5, 3)`` (object
    frame) at the new postures."""

    joints: FloatArray
    residuals: FloatArray
    within: NDArray[np.bool_]
    weights: FloatArray
    indices: FloatArray
    points: FloatArray


def _hand_step_compiled(
    hand: Hand,
    names: Sequence[str],
    frame: Transform,
    tips: ArrayLike,
    thetas: ArrayLike,
    null_gain: float = 0.0,
) -> HandStep | kernels.Declined:
    if not names:
        return kernels.DECLINED
    joints, residuals, within, weights, indices, points = _bindings.hand_step(
        frame.rotation,
        frame.translation,
        hand.slot_arrays(names),
        np.asarray(tips, dtype=float).reshape(-1, 3),
        np.asarray(thetas, dtype=float).reshape(-1, 4),
        null_gain=null_gain,
        h=_GRADIENT_STEP,
        flat=_FLAT_GRADIENT,
        steps=_NEWTON_STEPS,
        tol=_NEWTON_TOL,
        limit_tol=_LIMIT_TOL,
    )
    return HandStep(joints, residuals, within > 0.5, weights, indices, points)


@kernels.fast_path(_hand_step_compiled)
def hand_step(
    hand: Hand,
    names: Sequence[str],
    frame: Transform,
    tips: ArrayLike,
    thetas: ArrayLike,
    null_gain: float = 0.0,
) -> HandStep:
    """The fingers ``names`` of ``hand`` at frame ``frame`` (``T_O_H``) follow their contacts
    to fingertips ``tips`` ``(S, 3)`` (object frame) from postures ``thetas`` ``(S, 4)``: one
    :func:`follow_contacts` step each (a batch per kinematics), then what the Displacement
    Prerogative reports of the new postures. The kernels take the index as ``W³ √det(J Jᵀ)``
    (equal in exact arithmetic; see :mod:`mansoc.domain.kernels`)."""
    th = np.asarray(thetas, dtype=float).reshape(-1, 4)
    targets = hand.to_fingers(names, frame, np.asarray(tips, dtype=float).reshape(-1, 3))
    joints = np.empty_like(th)
    residuals = np.empty(len(names))
    within = np.empty(len(names), dtype=bool)
    weights = np.empty(len(names))
    indices = np.empty(len(names))
    for rows in hand.kinematic_groups(names):
        model = hand.model.finger(names[rows[0]]).model
        joints[rows], residuals[rows] = follow_contacts(model, th[rows], targets[rows], null_gain)
        within[rows] = model.within_limits(joints[rows], _LIMIT_TOL).astype(bool)
        weights[rows] = model.joint_limit_weight(joints[rows])
        indices[rows] = weights[rows] ** 3 * model.manipulability(joints[rows])
    points = hand.finger_points_many(names, frame, joints)
    return HandStep(joints, residuals, within, weights, indices, points)
