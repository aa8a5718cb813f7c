"""What the conditioning agents know of the world: the models, and the questions they share.

The :class:`ConditioningModels` bundle is built once by the experiment (the composition root)
and handed to every agent; it is immutable, and holds nothing a run works out. What a run works
out once and asks again — the transform each ``hand_frame`` entry stands for, the contact system
of each ``contacts`` entry, the fingers' reaches of recent states — is its
:class:`ConditioningMemo`, made by the run and passed explicitly to the agents that share it (as
pinocchio separates a model from its data). :func:`reach_all` is the Finger Prerogative's
knowledge — whether each finger reaches its contact for a hypothetical hand frame and contact
system — which the Object and Hand Prerogatives consult when they weigh hypothetical states.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mansoc.domain.arm import ArmBound
from mansoc.domain.compliance import hand_compliance_errors
from mansoc.domain.conditioning import contact_points
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem, GraspObject
from mansoc.domain.hand import FingerReach, Hand, Reaches
from mansoc.domain.mesh import MeshContactSystem, MeshPoint, mesh_contacts
from mansoc.domain.objects import Surface
from mansoc.domain.task import Task
from mansoc.society.state import ContactsState, ContactState, FingerState, HandFrameState

__all__ = [
    "ConditioningMemo",
    "ConditioningModels",
    "FrameReaches",
    "contacts_state",
    "finger_state",
    "frame_compliance_errors",
    "reach_all",
    "reach_every",
    "reach_frame_arrays",
    "reach_frames",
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
    # The arm that carries the hand: a hand frame it cannot reach is no candidate.
    arm: ArmBound | None = None
    object_descent: str = "gauss_newton"

    @property
    def free(self) -> tuple[bool, ...]:
        return tuple(not f for f in self.fixed)

    @functools.cached_property
    def virtual(self) -> Surface:
        """The virtual object a finger's moves on the real hand are planned against: the
        object inflated by the clearance (the links' thickness), so a finger replaced during a
        regrasp, or coming at its contact, touches the real object with its fingertip alone.
        (Conditioning keeps the paper's kinematic check, links off the real surface.)"""
        return self.obj.surface.inflated(self.clearance)

    def contacts_of(self, state: ContactsState | None) -> ContactSystem:
        """The contact system a ``contacts`` entry describes (the start if there is none)."""
        if state is None:
            return self.start
        if isinstance(self.start, MeshContactSystem):
            points = []
            for c in state.contacts:
                assert c.face is not None, "a mesh contact has a surface point"
                assert c.bary is not None, "a mesh contact has a surface point"
                points.append(MeshPoint(c.face, (c.bary[0], c.bary[1], c.bary[2])))
            return mesh_contacts(self.obj, points)
        return self.obj.contacts(
            np.array([c.u for c in state.contacts]), np.array([c.v for c in state.contacts])
        )


_MEMO_SIZE = 64
_RECENT = 4


@dataclass(eq=False)
class ConditioningMemo:
    """What one run works out once and asks again, shared by its agents (see the module doc)."""

    # Reaches by (hand frame, contact sites), rounded: the Hand Prerogative scores the frame it
    # moves to, and the Finger Prerogative and the next request ask again.
    reaches: dict[bytes, dict[int, FingerReach]] = field(default_factory=dict)
    # The last few reaches by the very frame and contact system objects (the agents share them
    # by entry), before the rounded key is worked out.
    recent: list[tuple[Transform, ContactSystem, dict[int, FingerReach]]] = field(
        default_factory=list
    )
    # The hand frame each recent ``hand_frame`` entry stands for, by the entry (entries are
    # immutable, so identity will do): the writer's own transform, not a quaternion round trip.
    frames: list[tuple[HandFrameState, Transform]] = field(default_factory=list)
    # Likewise the contact system of each recent ``contacts`` entry.
    systems: list[tuple[ContactsState, ContactSystem]] = field(default_factory=list)

    def frame_of(self, state: HandFrameState) -> Transform:
        """The transform a ``hand_frame`` entry describes."""
        for known, frame in self.frames:
            if known is state:
                return frame
        frame = Transform.from_quaternion(state.quaternion_xyzw, state.position)
        self.frame_written(state, frame)
        return frame

    def frame_written(self, state: HandFrameState, frame: Transform) -> None:
        """Remember that ``state`` (about to be written) describes ``frame``."""
        self.frames.insert(0, (state, frame))
        del self.frames[_RECENT:]

    def contacts_from(
        self, models: ConditioningModels, state: ContactsState | None
    ) -> ContactSystem:
        """:meth:`ConditioningModels.contacts_of`, the same object for the same entry, so its
        frames and wrenches are worked out once."""
        if state is None:
            return models.start
        for known, cs in self.systems:
            if known is state:
                return cs
        cs = models.contacts_of(state)
        self.systems.insert(0, (state, cs))
        del self.systems[_RECENT:]
        return cs

    def recall(self, frame: Transform, cs: ContactSystem) -> dict[int, FingerReach] | None:
        """The reaches remembered for ``frame`` and ``cs``, or None."""
        for f, c, recent in self.recent:
            if f is frame and c is cs:
                return dict(recent)
        known = self.reaches.get(_reach_key(frame, cs))
        return None if known is None else dict(known)

    def remember(
        self, frame: Transform, cs: ContactSystem, reaches: dict[int, FingerReach]
    ) -> None:
        """Keep a frame's reaches for the next :func:`reach_all` of the same state."""
        if len(self.reaches) >= _MEMO_SIZE:
            self.reaches.pop(next(iter(self.reaches)))  # the oldest
        self.reaches[_reach_key(frame, cs)] = dict(reaches)
        self.recent.insert(0, (frame, cs, dict(reaches)))
        del self.recent[_RECENT:]


def reach_all(
    models: ConditioningModels,
    frame: Transform,
    cs: ContactSystem,
    only: tuple[int, ...] | None = None,
    memo: ConditioningMemo | None = None,
) -> dict[int, FingerReach]:
    """Each finger's reach of its contact (on the virtual object), keyed by contact index;
    with ``memo``, remembered for the run (all of them only)."""
    hand = models.hand
    if hand is None:
        return {}
    if only is None and memo is not None:
        known = memo.recall(frame, cs)
        if known is not None:
            return known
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
    if only is None and memo is not None:
        memo.remember(frame, cs, out)
    return out


def reach_every(
    models: ConditioningModels, frame: Transform, cs: ContactSystem, only: tuple[int, ...]
) -> bool:
    """Whether every finger at the contacts ``only`` reaches its contact from ``frame`` — the
    Object Prerogative's check of a migration: :func:`reach_all`'s verdict
    (:meth:`Hand.all_reach`), without a :class:`FingerReach` per finger."""
    hand = models.hand
    rows = [i for i in only if models.fingers[i] is not None]
    if hand is None or not rows:
        return True
    p, n = contact_points(cs)
    targets = p[rows] - models.clearance * n[rows]
    names = [models.fingers[i] or "" for i in rows]
    return hand.all_reach(names, frame, targets, models.obj.surface)


def _reach_key(frame: Transform, cs: ContactSystem) -> bytes:
    # Rounded: the frame read back from the blackboard (quaternion, position) differs from the
    # Hand Prerogative's own by round-off only.
    return np.round(np.concatenate([frame.matrix.ravel(), cs.sites]), 12).tobytes()


@dataclass(frozen=True, eq=False)
class FrameReaches:
    """Every finger's reach of its contact from each of ``F`` hand frames (rotations
    ``(F, 3, 3)``, origins ``(F, 3)``), as arrays: row ``k · n + j`` is frame ``k``, finger
    slot ``j`` (contact ``contacts[j]``)."""

    rotations: FloatArray
    origins: FloatArray
    contacts: tuple[int, ...]
    reaches: Reaches

    def __len__(self) -> int:
        return int(self.rotations.shape[0])

    def frame(self, k: int) -> Transform:
        # The frames are transforms, or products of a transform with axis rotations.
        return Transform.unchecked(self.rotations[k], self.origins[k])

    @property
    def all_reach(self) -> NDArray[np.bool_]:
        """``(F,)``: every finger reaches its contact from that frame."""
        return np.asarray(self.reaches.reachable.reshape(len(self), -1).all(axis=1))

    def reachable(self, arm: ArmBound | None) -> NDArray[np.bool_]:
        """``(F,)``: every finger reaches its contact from that frame, and the arm (if any)
        reaches the frame with its joint margin."""
        ok = self.all_reach
        if arm is None or not ok.any():
            return ok
        live = np.flatnonzero(ok)
        ok = ok.copy()
        ok[live] = arm.reachable(self.rotations[live], self.origins[live])
        return ok

    @property
    def index_sum(self) -> FloatArray:
        """``(F,)``: the sum of the fingers' weighted indices."""
        return np.asarray(self.reaches.index.reshape(len(self), -1).sum(axis=1))

    def of(self, k: int) -> dict[int, FingerReach]:
        """Frame ``k``'s reaches, keyed by contact index (as :func:`reach_all`)."""
        n = len(self.contacts)
        return {i: self.reaches.reach(k * n + j) for j, i in enumerate(self.contacts)}


def reach_frames(
    models: ConditioningModels, frames: Sequence[Transform], cs: ContactSystem
) -> FrameReaches:
    """:func:`reach_all` for several hand frames at once, as arrays (one vectorised pass per
    kinematic model the fingers share)."""
    return reach_frame_arrays(
        models,
        np.array([frame.rotation for frame in frames]).reshape(-1, 3, 3),
        np.array([frame.translation for frame in frames]).reshape(-1, 3),
        cs,
    )


def reach_frame_arrays(
    models: ConditioningModels, rotations: FloatArray, origins: FloatArray, cs: ContactSystem
) -> FrameReaches:
    """:func:`reach_frames` for hand frames given as rotations ``(F, 3, 3)`` and origins
    ``(F, 3)``."""
    hand = models.hand
    slots = tuple(i for i, finger in enumerate(models.fingers) if finger is not None)
    n = rotations.shape[0]
    if hand is None or n == 0 or not slots:
        return FrameReaches(rotations, origins, (), Reaches.unreached([]))
    targets = (cs.frame.p - models.clearance * cs.frame.n)[list(slots)]
    reaches = hand.reach_rows(
        [models.fingers[i] or "" for i in slots] * n,
        np.repeat(rotations, len(slots), axis=0),
        np.repeat(origins, len(slots), axis=0),
        np.tile(targets, (n, 1)),
        models.obj.surface,
    )
    return FrameReaches(rotations, origins, slots, reaches)


def frame_compliance_errors(
    models: ConditioningModels, batch: FrameReaches, cs: ContactSystem, live: NDArray[np.intp]
) -> FloatArray:
    """The compliance task error (:func:`mansoc.domain.compliance.hand_compliance_errors`) of
    each frame ``live`` of ``batch``, whose fingers all reach: one batch for all of them."""
    hand = models.hand
    assert hand is not None
    n = len(batch.contacts)
    sel = (live[:, None] * n + np.arange(n)).ravel()  # the live frames' rows
    return hand_compliance_errors(
        hand,
        cs,
        models.task,
        batch.rotations[live],
        batch.reaches.joints[sel].reshape(live.size, n, 4),
        np.array(batch.contacts, dtype=np.intp),
        batch.reaches.fingers[:n],
    )


def contacts_state(models: ConditioningModels, cs: ContactSystem, iteration: int) -> ContactsState:
    p, n = contact_points(cs)  # from the sites where the kernels know the object
    points = cs.points if isinstance(cs, MeshContactSystem) else None
    return ContactsState(
        iteration=iteration,
        contacts=[
            ContactState(
                name=models.names[i],
                finger=models.fingers[i],
                fixed=models.fixed[i],
                u=float(cs.u[i]),
                v=float(cs.v[i]),
                position=[float(x) for x in p[i]],
                normal=[float(x) for x in n[i]],
                face=None if points is None else points[i].face,
                bary=None if points is None else list(points[i].bary),
            )
            for i in range(len(cs))
        ],
    )


def finger_state(
    hand: Hand, name: str, contact: str, joints: FloatArray, index: float, frame: Transform
) -> FingerState:
    """A finger on its contact at ``joints`` from hand frame ``frame``: its fingertip and joint
    points in the object frame, with its weighted ``index``."""
    pts = hand.finger_points(name, frame, joints)
    return FingerState(
        name=name,
        contact=contact,
        reachable=True,
        joints=[float(x) for x in joints],
        index=index,
        tip=[float(x) for x in pts[-1]],
        points=[[float(x) for x in p] for p in pts],
    )
