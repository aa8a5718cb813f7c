"""The Hand Prerogative's compliance score: the task error of the contacts as the fingers can
apply them.

Each contact column ``f`` is scaled by its finger's weighted velocity-ellipsoid radius along
``f`` — ``W / sqrt(f̂ᵀ (J Jᵀ)⁻¹ f̂)``, normalised by the finger's reach — i.e. the weighted PCAs
applied to the object through the local normal and about the object's centre; contacts without
a finger keep their full capability. :func:`compliance_errors` is the definition over any batch
of fingers; :func:`hand_compliance_errors` scores ``F`` candidate hand frames at once, compiled
where the kernels are in use (:mod:`mansoc.domain.kernels`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from mansoc.domain import _bindings, kernels
from mansoc.domain.contact import RANK_TOLERANCE
from mansoc.domain.grasp import ContactSystem
from mansoc.domain.hand import Hand
from mansoc.domain.task import Task, task_errors

__all__ = ["capacity_arrays", "compliance_errors", "hand_compliance_errors"]

FloatArray = NDArray[np.float64]


def compliance_errors(
    cs: ContactSystem,
    task: Task,
    systems: int,
    batch: NDArray[np.intp],
    rows: NDArray[np.intp],
    jjt: FloatArray,
    factor: FloatArray,
) -> FloatArray:
    """Task errors of ``systems`` copies of the contact system as the fingers can apply it:
    finger ``n`` acts in system ``batch[n]`` at contact ``rows[n]``, with ``J Jᵀ`` ``jjt[n]`` in
    the object frame and ``W / reach`` ``factor[n]``; each of its contact's columns is scaled by
    ``W / reach`` times the finger's velocity-ellipsoid radius along it."""
    unit = cs.unit_forces  # (k, m, 3)
    w = np.repeat(cs.wrenches[None], systems, axis=0)  # (B, k, 6, m)
    if len(rows):
        # The velocity ellipsoid's radius along each column, all fingers of all frames at once.
        lam, vec = np.linalg.eigh(jjt)
        lam = np.maximum(lam, 1e-16)
        proj = unit[rows] @ vec  # (n, m, 3)
        radius = 1.0 / np.sqrt(np.sum(proj**2 / lam[:, None, :], axis=-1))  # (n, m)
        w[batch, rows] = w[batch, rows] * (factor[:, None] * radius)[:, None, :]
    return task_errors(w, task)


def capacity_arrays(
    hand: Hand, frame_rotations: FloatArray, fingers: Sequence[str], joints: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """For ``N`` fingers — hand frame rotation ``(N, 3, 3)``, name, joints ``(N, 4)`` — the
    Jacobian's ``J Jᵀ`` in the object frame ``(N, 3, 3)``, the joint-limit weight ``W`` and the
    finger's reach ``(N,)``, the Jacobians in one batch per kinematic model the fingers share."""
    n = len(fingers)
    mount_rot = np.array([hand.model.finger(name).mount.rotation for name in fingers])
    rot = frame_rotations @ mount_rot
    jac = np.empty((n, 3, 4))
    weight = np.empty(n)
    reach = np.empty(n)
    for rows in hand.kinematic_groups(fingers):
        model = hand.model.finger(fingers[rows[0]]).model
        jac[rows] = model.tip_and_jacobian_many(joints[rows])[1]
        weight[rows] = model.joint_limit_weight(joints[rows])
        reach[rows] = model.reach
    jjt = rot @ (jac @ np.swapaxes(jac, 1, 2)) @ np.swapaxes(rot, 1, 2)
    return jjt, weight, reach


def _compiled(
    hand: Hand,
    cs: ContactSystem,
    task: Task,
    rotations: FloatArray,
    joints: FloatArray,
    contacts: NDArray[np.intp],
    fingers: Sequence[str],
) -> FloatArray:
    return _bindings.compliance_errors(
        rotations,
        joints,
        contacts,
        hand.slot_arrays(fingers),
        cs.unit_forces,
        cs.wrenches,
        task.requirements(),
        RANK_TOLERANCE,
        distance=task.distance,
    )


@kernels.fast_path(_compiled)
def hand_compliance_errors(
    hand: Hand,
    cs: ContactSystem,
    task: Task,
    rotations: FloatArray,
    joints: FloatArray,
    contacts: NDArray[np.intp],
    fingers: Sequence[str],
) -> FloatArray:
    """The compliance task error ``(F,)`` of ``F`` hand frames (rotations ``(F, 3, 3)``), with
    ``S`` finger slots: finger ``fingers[s]`` at contact ``contacts[s]``, its joints
    ``joints[f, s]`` ``(F, S, 4)``."""
    frames, slots = joints.shape[0], len(fingers)
    jjt, weight, reach = capacity_arrays(
        hand,
        np.repeat(rotations, slots, axis=0),
        list(fingers) * frames,
        joints.reshape(-1, 4),
    )
    return compliance_errors(
        cs,
        task,
        frames,
        np.repeat(np.arange(frames), slots),
        np.tile(np.asarray(contacts, dtype=np.intp), frames),
        jjt,
        weight / reach,
    )
