"""What the conditioning agents know of the world: the models, and the questions they share.

The :class:`ConditioningModels` bundle is built once by the experiment (the composition root)
and handed to every agent; it is immutable. :func:`reach_all` is the Finger Prerogative's
knowledge — whether each finger reaches its contact for a hypothetical hand frame and contact
system — which the Object and Hand Prerogatives consult when they weigh hypothetical states.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem, GraspObject
from mansoc.domain.hand import FingerReach, Hand
from mansoc.domain.task import Task
from mansoc.society.state import ContactsState, ContactState

__all__ = [
    "ConditioningModels",
    "contacts_state",
    "finger_capacities",
    "finger_capacities_many",
    "reach_all",
    "reach_all_frames",
    "remember_reach",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ConditioningModels:
    """The models and settings of one conditioning run."""

    obj: GraspObject
    task: Task
    start: ContactSystem
    names: tuple[str, ...]
    fingers: tuple[str | None, ...]
    fixed: tuple[bool, ...]
    hand: Hand | None
    hand_frame: Transform | None
    clearance: float
    max_iterations: int
    tolerance: float
    object_step: float
    hand_step: float
    hand_rotation_step: float
    min_hand_step: float
    hand_pattern_moves: bool
    # Reaches already worked out, by (hand frame, contact sites): the Hand Prerogative scores
    # the frame it moves to, and the Finger Prerogative and the next request ask again.
    _reaches: dict[bytes, dict[int, FingerReach]] = field(
        default_factory=dict, repr=False, compare=False
    )

    @property
    def free(self) -> tuple[bool, ...]:
        return tuple(not f for f in self.fixed)

    def contacts_from(self, state: ContactsState | None) -> ContactSystem:
        """The contact system a ``contacts`` entry describes (the start if there is none)."""
        if state is None:
            return self.start
        return self.obj.contacts(
            np.array([c.u for c in state.contacts]), np.array([c.v for c in state.contacts])
        )


def reach_all(
    models: ConditioningModels,
    frame: Transform,
    cs: ContactSystem,
    only: tuple[int, ...] | None = None,
) -> dict[int, FingerReach]:
    """Each finger's reach of its contact (on the virtual object), keyed by contact index."""
    hand = models.hand
    if hand is None:
        return {}
    if only is None:
        known = models._reaches.get(_reach_key(frame, cs))
        if known is not None:
            return dict(known)
    targets = cs.frame.p - models.clearance * cs.frame.n
    which = [
        (i, finger)
        for i, finger in enumerate(models.fingers)
        if finger is not None and (only is None or i in only)
    ]
    reaches = hand.reach_pairs(
        [(finger, frame, targets[i]) for i, finger in which], models.obj.surface
    )
    out = {i: r for (i, _), r in zip(which, reaches, strict=True)}
    if only is None:
        remember_reach(models, frame, cs, out)
    return out


_MEMO_SIZE = 64


def _reach_key(frame: Transform, cs: ContactSystem) -> bytes:
    # Rounded: the frame read back from the blackboard (quaternion, position) differs from the
    # Hand Prerogative's own by round-off only.
    return np.round(np.concatenate([frame.matrix.ravel(), cs.u, cs.v]), 12).tobytes()


def remember_reach(
    models: ConditioningModels, frame: Transform, cs: ContactSystem, reaches: dict[int, FingerReach]
) -> None:
    """Keep a frame's reaches for the next :func:`reach_all` of the same state."""
    memo = models._reaches
    if len(memo) >= _MEMO_SIZE:
        memo.pop(next(iter(memo)))  # the oldest
    memo[_reach_key(frame, cs)] = dict(reaches)


def reach_all_frames(
    models: ConditioningModels,
    frames: Sequence[Transform],
    cs: ContactSystem,
    *,
    remember: bool = True,
) -> list[dict[int, FingerReach]]:
    """:func:`reach_all` for several hand frames at once (one vectorised pass per finger).

    ``remember=False``: the caller keeps (with :func:`remember_reach`) only the one it takes.
    """
    hand = models.hand
    out: list[dict[int, FingerReach]] = [{} for _ in frames]
    if hand is None or not frames:
        return out
    targets = cs.frame.p - models.clearance * cs.frame.n
    which = [
        (k, i, finger)
        for k in range(len(frames))
        for i, finger in enumerate(models.fingers)
        if finger is not None
    ]
    reaches = hand.reach_pairs(
        [(finger, frames[k], targets[i]) for k, i, finger in which], models.obj.surface
    )
    for (k, i, _), r in zip(which, reaches, strict=True):
        out[k][i] = r
    if remember:
        for frame, reaches_k in zip(frames, out, strict=True):
            remember_reach(models, frame, cs, reaches_k)
    return out


def finger_capacities(
    models: ConditioningModels, frame: Transform, reaches: dict[int, FingerReach]
) -> list[tuple[FloatArray, float, float] | None]:
    """``(J Jᵀ in the object frame, W, reach)`` per contact with a finger, else ``None``."""
    return finger_capacities_many(models, [frame], [reaches])[0]


def finger_capacities_many(
    models: ConditioningModels,
    frames: Sequence[Transform],
    reaches: Sequence[dict[int, FingerReach]],
) -> list[list[tuple[FloatArray, float, float] | None]]:
    """:func:`finger_capacities` for several hand frames, the Jacobians all in one batch."""
    out: list[list[tuple[FloatArray, float, float] | None]] = [
        [None] * len(models.names) for _ in frames
    ]
    hand = models.hand
    if hand is None:
        return out
    which = [(k, i, r) for k, rs in enumerate(reaches) for i, r in rs.items()]
    if not which:
        return out
    joints = np.array([r.joints for _, _, r in which])
    frame_rot = np.array([f.rotation for f in frames])
    mount_rot = np.array([hand.model.finger(r.finger).mount.rotation for _, _, r in which])
    rot = frame_rot[[k for k, _, _ in which]] @ mount_rot
    jac = np.empty((len(which), 3, 4))
    weight = np.empty(len(which))
    reach = np.empty(len(which))
    groups: dict[str, list[int]] = {}
    for n, (_, _, r) in enumerate(which):
        groups.setdefault(hand.workspaces[r.finger].key, []).append(n)
    for rows in groups.values():  # one batch per kinematic model the fingers share
        model = hand.model.finger(which[rows[0]][2].finger).model
        jac[rows] = model.tip_and_jacobian_many(joints[rows])[1]
        weight[rows] = model.joint_limit_weight(joints[rows])
        reach[rows] = model.reach
    jjt = rot @ (jac @ np.swapaxes(jac, 1, 2)) @ np.swapaxes(rot, 1, 2)
    for n, (k, i, _) in enumerate(which):
        out[k][i] = (jjt[n], float(weight[n]), float(reach[n]))
    return out


def contacts_state(models: ConditioningModels, cs: ContactSystem, iteration: int) -> ContactsState:
    f = cs.frame
    return ContactsState(
        iteration=iteration,
        contacts=[
            ContactState(
                name=models.names[i],
                finger=models.fingers[i],
                fixed=models.fixed[i],
                u=float(cs.u[i]),
                v=float(cs.v[i]),
                position=[float(x) for x in f.p[i]],
                normal=[float(x) for x in f.n[i]],
            )
            for i in range(len(cs))
        ],
    )
