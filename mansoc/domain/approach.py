"""How a finger comes at its planned contact: a pre-grasp posture out along the normal.

The hand opens to :data:`OPEN_POSTURE` (every digit nearly straight); each finger then moves in
joint space to the posture whose tip stands off its contact along the normal — the farthest of
:data:`STANDOFFS` that it reaches with every link clear of the object, along a path that never
touches it — and comes in along the normal from there.

A finger replaced during a regrasp (:func:`replacement_path`) goes the same way round: it backs
off its contact along the normal to a retreat posture (or, at the edge of its workspace,
part of the way to the open posture), moves in joint space to the approach posture of its new
site — straight there if that path keeps every link off the virtual object (the object
inflated by the clearance, the links' thickness), else by way of the open posture — and comes
in along the new normal with a guarded move. Only the retreat, which starts where conditioning
put the finger (links off the real surface), is checked against the real object. Every leg is
a straight line in joint space, which is what both hand proxies execute for a joint-space move,
so the path checked is the path taken.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mansoc.domain.geometry import Transform, as_vector
from mansoc.domain.hand import Hand
from mansoc.domain.objects import Surface
from mansoc.domain.reach import links_clearance

__all__ = [
    "OPEN_POSTURE",
    "STANDOFFS",
    "Approach",
    "ReplacementPath",
    "approach_posture",
    "replacement_path",
]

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
    start: FloatArray | None = None,
    leaving: bool = False,
    path_surface: Surface | None = None,
) -> Approach | None:
    """The farthest of :data:`STANDOFFS` from which finger ``name`` comes at its planned
    contact (``joints``; ``normal`` the contact's inward normal, the approach direction, in
    the object frame): the posture there reaches it (Newton steps from ``joints``) with every
    link and the tip at least ``clearance`` off ``surface``, and the straight joint-space path
    to it from ``start`` (default the open posture) never touches ``path_surface`` (default
    ``surface``); ``leaving``: the path starts at the contact posture itself, so its first
    posture, which touches, is not counted. None when no standoff qualifies."""
    start = OPEN_POSTURE if start is None else start
    along = surface if path_surface is None else path_surface
    spec = hand.model.finger(name)
    model = spec.model
    q_site = np.asarray(joints, dtype=float)
    n = as_vector(normal)
    tip_o = hand.finger_points(name, hand_frame, q_site)[-1]
    to_finger = (hand_frame @ spec.mount).inverse()
    for d in STANDOFFS:
        ik = model.refine(to_finger.apply(tip_o - d * n), q_site, steps=30)
        if not ik.converged:
            continue
        end = _clearances(hand, name, hand_frame, ik.joints[None, :], surface)
        if end.min() < clearance:
            continue
        origin = q_site if leaving else start
        if _clear(hand, name, hand_frame, origin, ik.joints, along, samples, leaving=leaving):
            return Approach(d, ik.joints)
    return None


def _clearances(
    hand: Hand, name: str, hand_frame: Transform, path: FloatArray, surface: Surface
) -> FloatArray:
    """Per posture of ``path`` ``(N, 4)``: the least of its links' and its tip's distance to
    ``surface``."""
    pts = hand.finger_points_many([name] * len(path), hand_frame, path)
    links = links_clearance(pts, surface)
    tips = surface.signed_distance(pts[:, -1, :])
    return np.minimum(links, tips)


def _clear(
    hand: Hand,
    name: str,
    hand_frame: Transform,
    q_from: FloatArray,
    q_to: FloatArray,
    surface: Surface,
    samples: int,
    *,
    leaving: bool = False,
) -> bool:
    """Whether the straight joint-space line from ``q_from`` to ``q_to`` never touches
    ``surface`` (``leaving``: it starts in contact, so its first posture is not counted)."""
    alphas = np.linspace(0.0, 1.0, samples)[:, None]
    path = q_from + alphas * (q_to - q_from)
    d = _clearances(hand, name, hand_frame, path[1:] if leaving else path, surface)
    return bool((d > 0).all())


RETREATS = (0.25, 0.5, 0.75, 1.0)
"""Fractions of the way from a contact posture to the open posture tried as a retreat when
the finger cannot back off along the normal (at its workspace's edge), nearest first."""


def _back_off(
    hand: Hand,
    name: str,
    hand_frame: Transform,
    joints: ArrayLike,
    surface: Surface,
    clearance: float,
    samples: int,
) -> Approach | None:
    """A retreat toward the open posture: the nearest of :data:`RETREATS` with every link
    ``clearance`` off ``surface``, reached along a line that leaves the surface."""
    q = np.asarray(joints, dtype=float)
    for a in RETREATS:
        goal = q + a * (OPEN_POSTURE - q)
        if _clearances(hand, name, hand_frame, goal[None, :], surface).min() < clearance:
            continue
        if _clear(hand, name, hand_frame, q, goal, surface, samples, leaving=True):
            return Approach(0.0, goal)
    return None


@dataclass(frozen=True)
class ReplacementPath:
    """How a lifted finger reaches its new site: joint-space moves through ``postures`` in
    order (the retreat off the old contact, perhaps the open posture, then the new site's
    approach posture ``standoff`` metres out along its normal), then a guarded move in."""

    postures: tuple[FloatArray, ...]
    standoff: float


def replacement_path(
    hand: Hand,
    name: str,
    hand_frame: Transform,
    from_joints: ArrayLike | None,
    from_normal: ArrayLike,
    to_joints: ArrayLike,
    to_normal: ArrayLike,
    surface: Surface,
    *,
    clearance: float,
    samples: int = 24,
) -> ReplacementPath | None:
    """Finger ``name``'s way from its contact (``from_joints``, inward normal ``from_normal``,
    object frame) to a new one (``to_joints``, ``to_normal``) round the object: see the module
    doc; ``from_joints`` None: the finger is off the object, in the open posture. None when
    there is no retreat, no approach, or no clear way between them."""
    if from_joints is None:
        retreat: Approach | None = Approach(0.0, OPEN_POSTURE.copy())
    else:
        retreat = approach_posture(
            hand,
            name,
            hand_frame,
            from_joints,
            from_normal,
            surface,
            clearance=clearance,
            samples=samples,
            leaving=True,
        ) or _back_off(hand, name, hand_frame, from_joints, surface, clearance, samples)
    if retreat is None:
        return None
    virtual = surface.inflated(clearance)
    for via in ((), (OPEN_POSTURE,)):
        approach = approach_posture(
            hand,
            name,
            hand_frame,
            to_joints,
            to_normal,
            surface,
            clearance=clearance,
            samples=samples,
            start=via[-1] if via else retreat.posture,
            path_surface=virtual,
        )
        if approach is None:
            continue
        legs = (retreat.posture, *via, approach.posture)
        if all(
            _clear(hand, name, hand_frame, a, b, virtual, samples)
            for a, b in itertools.pairwise(legs)
        ):
            return ReplacementPath(tuple(np.array(q) for q in legs), approach.standoff)
    return None
