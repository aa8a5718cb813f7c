"""The hand: fingers mounted on a palm, and where the hand frame sits relative to the object.

A :class:`HandModel` is data (the Utah/MIT hand comes from ``configs/hands/utah_mit.yaml``):
each finger has a kinematic model and a mount ``T_H_F``, the pose of its base frame F in the
hand frame H. The hand frame relative to the object is ``T_O_H``. A :class:`Hand` binds the
model to each finger's workspace model, and answers the Finger Prerogative's question for a
contact: does the assigned finger reach it, with which joints, and how well conditioned.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mansoc.domain import _bindings, kernel_args, kernels
from mansoc.domain.finger import FingerModel
from mansoc.domain.geometry import Transform, as_vector
from mansoc.domain.objects import Surface
from mansoc.domain.reach import into_frames, links_clearance, reach_group
from mansoc.domain.workspace import WorkspaceModel

__all__ = [
    "FingerReach",
    "FingerSpec",
    "Hand",
    "HandBody",
    "HandModel",
    "Reaches",
    "joint_torques",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class FingerSpec:
    """One finger: its name, kinematics and mount ``T_H_F`` on the palm."""

    name: str
    model: FingerModel
    mount: Transform


@dataclass(frozen=True)
class HandBody:
    """What physics needs of the hand besides its kinematics (a simulated hand's links as
    capsules): link radius and masses, joint torque limits and damping. The fingertip is the
    distal capsule's end, so a fingertip point planned ``link_radius`` out from the surface
    (the hand's clearance) touches it."""

    link_radius: float = 0.003  # m
    link_mass: tuple[float, float, float] = (0.030, 0.020, 0.015)  # kg, proximal to distal
    joint_torque_max: tuple[float, float, float, float] = (2.0, 2.5, 1.5, 1.0)  # N·m
    joint_damping: float = 0.02  # N·m·s/rad

    def __post_init__(self) -> None:
        values = (self.link_radius, *self.link_mass, *self.joint_torque_max)
        if not all(np.isfinite(values)) or min(values) <= 0 or self.joint_damping < 0:
            raise ValueError("hand body: radii, masses and torque limits must be positive")


@dataclass(frozen=True, eq=False)
class HandModel:
    """A named set of fingers on a palm (palm size for drawing and collision, metres), and
    the hand's body for physics."""

    name: str
    fingers: tuple[FingerSpec, ...]
    palm_size: FloatArray
    body: HandBody = field(default_factory=HandBody)

    def __post_init__(self) -> None:
        names = [f.name for f in self.fingers]
        if len(set(names)) != len(names):
            raise ValueError("finger names must be unique")
        object.__setattr__(self, "palm_size", as_vector(self.palm_size))

    @property
    def finger_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fingers)

    def finger(self, name: str) -> FingerSpec:
        for spec in self.fingers:
            if spec.name == name:
                return spec
        raise KeyError(f"hand {self.name!r} has no finger {name!r}")


@dataclass(frozen=True, eq=False)
class FingerReach:
    """Whether a finger reaches a contact point, and how (joints, index, residual)."""

    finger: str
    reachable: bool
    joints: FloatArray
    index: float
    residual: float
    target: FloatArray  # the contact point in the finger's base frame
    collides: bool = False  # the posture would put a link inside the object
    points: FloatArray | None = None  # joint points (5, 3) in the object frame, if reachable

    def to_json(self) -> dict[str, object]:
        return {
            "name": self.finger,
            "reachable": self.reachable,
            "joints": [float(x) for x in self.joints] if self.reachable else None,
            "index": float(self.index),
            "residual": float(self.residual) if np.isfinite(self.residual) else None,
            "collides": self.collides,
        }


@dataclass(frozen=True, eq=False)
class Reaches:
    """:class:`FingerReach` of ``N`` (finger, hand frame, point) triples, as arrays."""

    fingers: tuple[str, ...]
    reachable: NDArray[np.bool_]  # (N,)
    joints: FloatArray  # (N, 4)
    index: FloatArray  # (N,), 0 where not reachable
    residual: FloatArray  # (N,)
    targets: FloatArray  # (N, 3), in the fingers' base frames
    collides: NDArray[np.bool_]  # (N,)
    points: FloatArray  # (N, 5, 3): joint points in the object frame where reachable

    @classmethod
    def unreached(cls, fingers: Sequence[str]) -> Reaches:
        """Rows for ``fingers`` that reach nothing yet (to be filled in)."""
        n = len(fingers)
        return cls(
            tuple(fingers),
            np.zeros(n, dtype=bool),
            np.full((n, 4), np.nan),
            np.zeros(n),
            np.full(n, np.inf),
            np.zeros((n, 3)),
            np.zeros(n, dtype=bool),
            np.full((n, 5, 3), np.nan),
        )

    def reach(self, n: int) -> FingerReach:
        reachable = bool(self.reachable[n])
        return FingerReach(
            self.fingers[n],
            reachable,
            self.joints[n],
            float(self.index[n]),
            float(self.residual[n]),
            self.targets[n],
            bool(self.collides[n]),
            self.points[n] if reachable else None,
        )


@dataclass(frozen=True, eq=False)
class Hand:
    """A hand model with a workspace model per finger."""

    model: HandModel
    workspaces: Mapping[str, WorkspaceModel]
    # Arrays by finger-name sequence (see _cached).
    _mount_arrays: dict[tuple[str, ...], tuple[FloatArray, FloatArray]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    _slot_arrays: dict[tuple[str, ...], kernel_args.SlotArrays] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    _groups: dict[tuple[str, ...], list[list[int]]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        missing = set(self.model.finger_names) - set(self.workspaces)
        if missing:
            raise ValueError(f"no workspace model for fingers {sorted(missing)}")

    def to_finger(self, name: str, hand_frame: Transform, point_o: ArrayLike) -> FloatArray:
        """An object-frame point in finger ``name``'s base frame, hand at ``T_O_H``."""
        spec = self.model.finger(name)
        return (hand_frame @ spec.mount).inverse().apply(as_vector(point_o))

    def reach(
        self,
        name: str,
        hand_frame: Transform,
        point_o: ArrayLike,
        surface: Surface | None = None,
    ) -> FingerReach:
        """The Finger Prerogative for one contact: reach, joints and weighted index.

        With ``surface`` (the real object), a posture whose links would pass through the object
        does not count as reaching (``collides``).
        """
        return self.reach_many(name, [hand_frame], as_vector(point_o)[None, :], surface)[0]

    def reach_many(
        self,
        name: str,
        hand_frames: Sequence[Transform],
        points_o: ArrayLike,
        surface: Surface | None = None,
    ) -> list[FingerReach]:
        """:meth:`reach` for ``N`` (hand frame, object-frame point) pairs of one finger."""
        points = np.asarray(points_o, dtype=float).reshape(-1, 3)
        return self.reach_pairs(
            [(name, f, p) for f, p in zip(hand_frames, points, strict=True)], surface
        )

    def reach_pairs(
        self,
        pairs: Sequence[tuple[str, Transform, FloatArray]],
        surface: Surface | None = None,
    ) -> list[FingerReach]:
        """:meth:`reach` for any (finger, hand frame, object-frame point) triples at once."""
        batch = self.reach_arrays(pairs, surface)
        return [batch.reach(n) for n in range(len(pairs))]

    def reach_arrays(
        self,
        pairs: Sequence[tuple[str, Transform, FloatArray]],
        surface: Surface | None = None,
    ) -> Reaches:
        """:meth:`reach_pairs` as arrays (see :meth:`reach_rows`)."""
        return self.reach_rows(
            [name for name, _, _ in pairs],
            np.array([frame.rotation for _, frame, _ in pairs]).reshape(-1, 3, 3),
            np.array([frame.translation for _, frame, _ in pairs]).reshape(-1, 3),
            np.array([point for _, _, point in pairs], dtype=float).reshape(-1, 3),
            surface,
        )

    def reach_rows(
        self,
        names: Sequence[str],
        hand_rotations: FloatArray,
        hand_origins: FloatArray,
        points_o: FloatArray,
        surface: Surface | None = None,
    ) -> Reaches:
        """:meth:`reach` for ``N`` rows at once: finger ``names[n]``, hand frame ``T_O_H`` as
        rotations ``(N, 3, 3)`` and origins ``(N, 3)``, object-frame point ``(N, 3)`` — the
        Hand Prerogative's virtual displacements for all fingers, one :func:`reach_group` per
        workspace model the fingers share."""
        out = Reaches.unreached(names)
        for rows in self.kinematic_groups(names):
            every = len(rows) == len(names)
            sel = slice(None) if every else np.array(rows, dtype=np.intp)
            group = names if every else [names[n] for n in rows]
            rot, shift = self._bases(group, hand_rotations[sel], hand_origins[sel])
            model = self.model.finger(group[0]).model
            g = reach_group(rot, shift, points_o[sel], self.workspaces[group[0]], model, surface)
            hits = np.flatnonzero(g.reachable)
            out.points[hits if every else np.asarray(rows)[hits]] = g.points[hits]
            collides = g.clearance < 0
            ok = g.reachable & ~collides
            out.reachable[sel] = ok
            out.joints[sel] = g.joints
            out.index[sel] = np.where(ok, g.index, 0.0)
            out.residual[sel] = g.residual
            out.targets[sel] = g.targets
            out.collides[sel] = collides
        return out

    def all_reach(
        self,
        names: Sequence[str],
        hand_frame: Transform,
        points_o: FloatArray,
        surface: Surface | None = None,
    ) -> bool:
        """Whether every finger ``names[n]`` reaches ``points_o[n]`` (object frame) from one
        hand frame without a link inside ``surface``: :meth:`reach_rows`' verdict, without its
        arrays, stopping at the first kinematic group that fails."""
        for rows in self.kinematic_groups(names):
            group = [names[n] for n in rows]
            rot, shift = self._bases(group, hand_frame.rotation, hand_frame.translation)
            model = self.model.finger(group[0]).model
            g = reach_group(rot, shift, points_o[rows], self.workspaces[group[0]], model, surface)
            if not (g.reachable & ~(g.clearance < 0)).all():
                return False
        return True

    def link_clearance(
        self, name: str, hand_frame: Transform, joints: ArrayLike, surface: Surface
    ) -> float:
        """Smallest signed distance from the finger's links to ``surface``.

        The links are sampled along their length; the last fifth of the distal link, which
        meets the contact, is left out.
        """
        pts = self.finger_points(name, hand_frame, joints)
        return float(links_clearance(pts[None], surface)[0])

    def index_field(self, name: str, hand_frame: Transform, point_o: ArrayLike) -> float:
        """The interpolated workspace index at an object-frame point (0 when unreachable)."""
        target = self.to_finger(name, hand_frame, point_o)
        return float(self.workspaces[name].index_at(target))

    def finger_points(self, name: str, hand_frame: Transform, joints: ArrayLike) -> FloatArray:
        """The finger's joint and tip positions ``(5, 3)`` in the object frame."""
        out = self.finger_points_many([name], hand_frame, np.asarray(joints)[None, :])
        return np.asarray(out[0], dtype=float)

    def finger_points_many(
        self, names: Sequence[str], hand_frame: Transform, joints: ArrayLike
    ) -> FloatArray:
        """:meth:`finger_points` of several fingers ``(n, 5, 3)``, one batch per kinematics."""
        th = np.asarray(joints, dtype=float).reshape(-1, 4)
        local = np.empty((len(names), 5, 3))
        for rows in self.kinematic_groups(names):
            local[rows] = self.model.finger(names[rows[0]]).model.joint_points(th[rows])
        rot, shift = self.finger_bases(names, hand_frame)
        return np.asarray(np.einsum("nij,nkj->nki", rot, local) + shift[:, None, :])

    def kinematic_groups(self, names: Sequence[str]) -> list[list[int]]:
        """The positions in ``names`` grouped by the kinematics (workspace model) the fingers
        share: the batches of every vectorised pass over several fingers."""

        def build() -> list[list[int]]:
            groups: dict[str, list[int]] = {}
            for n, name in enumerate(names):
                groups.setdefault(self.workspaces[name].key, []).append(n)
            return list(groups.values())

        return [list(rows) for rows in _cached(self._groups, tuple(names), build)]

    def finger_bases(
        self, names: Sequence[str], hand_frame: Transform
    ) -> tuple[FloatArray, FloatArray]:
        """The fingers' base frames in the object frame, ``T_O_H @ mount``, as rotations
        ``(n, 3, 3)`` and origins ``(n, 3)``."""
        return self._bases(names, hand_frame.rotation, hand_frame.translation)

    def _bases(
        self, names: Sequence[str], r_h: FloatArray, t_h: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        # One hand frame (3, 3), (3,) for all fingers, or one per finger (n, 3, 3), (n, 3).
        r_m, t_m = self._mounts(names)
        if r_h.ndim == 2:
            return r_h @ r_m, t_m @ r_h.T + t_h
        return r_h @ r_m, np.einsum("nij,nj->ni", r_h, t_m) + t_h

    def _mounts(self, names: Sequence[str]) -> tuple[FloatArray, FloatArray]:
        """The mounts of ``names`` as rotations ``(n, 3, 3)`` and origins ``(n, 3)``."""

        def build() -> tuple[FloatArray, FloatArray]:
            specs = [self.model.finger(name) for name in names]
            return (
                np.array([spec.mount.rotation for spec in specs]).reshape(-1, 3, 3),
                np.array([spec.mount.translation for spec in specs]).reshape(-1, 3),
            )

        return _cached(self._mount_arrays, tuple(names), build)

    def slot_arrays(self, names: Sequence[str]) -> kernel_args.SlotArrays:
        """The mounts and kinematics of ``names``, as the compiled kernels take them."""

        def build() -> kernel_args.SlotArrays:
            specs = [self.model.finger(name) for name in names]
            return kernel_args.SlotArrays(
                *self._mounts(names),
                np.array([spec.model.links for spec in specs]),
                np.array([spec.model.abduction_offset for spec in specs]),
                np.array([spec.model.joint_min for spec in specs]),
                np.array([spec.model.joint_max for spec in specs]),
                np.array([spec.model.joint_nominal for spec in specs]),
                np.array([spec.model.reach for spec in specs]),
            )

        return _cached(self._slot_arrays, tuple(names), build)

    def to_fingers(
        self, names: Sequence[str], hand_frame: Transform, points_o: ArrayLike
    ) -> FloatArray:
        """Object-frame points ``(n, 3)``, each in its finger's base frame."""
        rot, shift = self.finger_bases(names, hand_frame)
        return into_frames(rot, shift, np.asarray(points_o, dtype=float))


def _joint_torques_compiled(
    hand: Hand, names: Sequence[str], frame: Transform, joints: ArrayLike, forces: ArrayLike
) -> FloatArray | kernels.Declined:
    if not names:
        return kernels.DECLINED
    return _bindings.joint_torques(
        frame.rotation,
        hand.slot_arrays(names),
        np.asarray(joints, dtype=float).reshape(-1, 4),
        np.asarray(forces, dtype=float).reshape(-1, 3),
    )


@kernels.fast_path(_joint_torques_compiled)
def joint_torques(
    hand: Hand, names: Sequence[str], frame: Transform, joints: ArrayLike, forces: ArrayLike
) -> FloatArray:
    """The joint torques ``τ = Jᵀ f`` ``(n, 4)`` of fingers ``names`` at postures ``joints``
    ``(n, 4)`` pressing with fingertip forces ``forces`` ``(n, 3)`` (object frame; each taken
    into its finger's base frame, ``T_O_H @ mount``), one Jacobian batch per kinematics."""
    th = np.asarray(joints, dtype=float).reshape(-1, 4)
    rots, _ = hand.finger_bases(names, frame)
    in_base = np.einsum("nji,nj->ni", rots, np.asarray(forces, dtype=float).reshape(-1, 3))
    out = np.empty((len(names), 4))
    for rows in hand.kinematic_groups(names):
        jac = hand.model.finger(names[rows[0]]).model.jacobian(th[rows])
        out[rows] = np.einsum("nji,nj->ni", jac, in_base[rows])
    return out


_T = TypeVar("_T")


def _cached(cache: dict[tuple[str, ...], _T], key: tuple[str, ...], build: Callable[[], _T]) -> _T:
    """``cache[key]``, built on first use; a cache past 64 entries starts afresh (the batches
    ask for a few finger sequences again and again)."""
    known = cache.get(key)
    if known is None:
        if len(cache) >= 64:
            cache.clear()
        known = cache[key] = build()
    return known
