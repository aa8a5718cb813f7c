"""The PUMA 560 arm: standard DH kinematics and analytic inverse kinematics.

Conventions: docs/conventions.md, PUMA 560.

Parameters as in Corke's Robotics Toolbox model: ``d = (0.6718, 0, 0.15005, 0.4318, 0, 0)``,
``a = (0, 0.4318, 0.0203, 0, 0, 0)``, ``α = (90°, 0, −90°, 90°, −90°, 0)``, and its joint limits
(q1 ±160°, q2 −45…225°, q3 −225…45°, q4 −110…170°, q5 ±100°, q6 ±266°).
Frame 6 sits at the spherical wrist's centre, so the position of the wrist fixes ``q1..q3``
(shoulder left/right, elbow up/down) and the orientation fixes ``q4..q6`` (wrist flip): eight
solutions in general. ``ik`` returns the one within limits nearest ``q_ref`` and raises
:class:`~mansoc.errors.UnreachableError` when there is none.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mansoc.domain import _bindings, kernels
from mansoc.domain.geometry import Transform
from mansoc.errors import UnreachableError

__all__ = ["REACH_HELPERS", "ArmBound", "Puma560", "reach_margins_loop"]

FloatArray = NDArray[np.float64]

_DEG = math.pi / 180


def _dh(theta: float, d: float, a: float, alpha: float) -> FloatArray:
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _margins_compiled(arm: Puma560, rotations: ArrayLike, origins: ArrayLike, /) -> FloatArray:
    rot = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
    org = np.asarray(origins, dtype=float).reshape(-1, 3)
    return _bindings.reach_margins(rot, org, arm.d, arm.a, arm.alpha, arm.qlim)


@dataclass(frozen=True, eq=False)
class Puma560:
    """PUMA 560 with standard DH parameters; angles in radians, lengths in metres."""

    d: FloatArray = field(default_factory=lambda: np.array([0.6718, 0, 0.15005, 0.4318, 0, 0]))
    a: FloatArray = field(default_factory=lambda: np.array([0, 0.4318, 0.0203, 0, 0, 0]))
    alpha: FloatArray = field(
        default_factory=lambda: np.array([90, 0, -90, 90, -90, 0], dtype=float) * _DEG
    )
    qlim: FloatArray = field(
        default_factory=lambda: (
            np.array(
                [[-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100], [-266, 266]],
                dtype=float,
            )
            * _DEG
        )
    )

    @property
    def q_ready(self) -> FloatArray:
        """A non-singular posture within the limits, the default IK reference.

        (Corke's ``qn`` has ``q3 = 180°``, outside his own ±135° limit, so it is not used.)
        """
        return np.asarray(np.array([0.0, 45.0, -45.0, 0.0, 45.0, 0.0]) * _DEG, dtype=float)

    def fk(self, q: ArrayLike) -> FloatArray:
        """Pose of frame 6 in the base frame, ``(4, 4)``."""
        qq = np.asarray(q, dtype=float).reshape(6)
        t = np.eye(4)
        for i in range(6):
            t = t @ _dh(float(qq[i]), float(self.d[i]), float(self.a[i]), float(self.alpha[i]))
        return t

    def within_limits(self, q: ArrayLike, tol: float = 1e-9) -> bool:
        qq = np.asarray(q, dtype=float)
        return bool(np.all(qq >= self.qlim[:, 0] - tol) and np.all(qq <= self.qlim[:, 1] + tol))

    def _wrist_solutions(self, r36: FloatArray, q4_ref: float) -> list[tuple[float, float, float]]:
        # R36 = Rz(q4) Ry(-q5) Rz(q6): ZYZ Euler angles with the middle one negated.
        cb = float(np.clip(r36[2, 2], -1.0, 1.0))
        sb = math.hypot(r36[0, 2], r36[1, 2])
        if sb < 1e-9:
            # Wrist singularity: only q4 ± q6 is determined; keep q4 at its reference. At
            # q5 = 0, R36 = Rz(q4 + q6); at q5 = −π, R36 = Rz(q4) diag(−1, 1, −1) Rz(q6), whose
            # first column is at the angle q4 − q6 + π.
            total = math.atan2(r36[1, 0], r36[0, 0])
            q4 = q4_ref
            q5 = 0.0 if cb > 0 else -math.pi
            q6 = total - q4 if cb > 0 else q4 - total + math.pi
            return [(q4, q5, q6)]
        out = []
        for sign in (1.0, -1.0):
            b = math.atan2(sign * sb, cb)
            a_ = math.atan2(sign * r36[1, 2], sign * r36[0, 2])
            c = math.atan2(sign * r36[2, 1], -sign * r36[2, 0])
            out.append((a_, -b, c))
        return out

    def ik_all(
        self, t: ArrayLike, q_ref: ArrayLike | None = None, margin: float = 0.0
    ) -> list[FloatArray]:
        """Every joint solution for the pose ``t`` within the joint limits less ``margin``
        (each joint wrapped by multiples of 2π to the value nearest ``q_ref`` there)."""
        tt = np.asarray(t, dtype=float)
        if tt.shape != (4, 4) or not np.all(np.isfinite(tt)):
            raise UnreachableError("target must be a finite 4x4 homogeneous transform")
        ref = self.q_ready if q_ref is None else np.asarray(q_ref, dtype=float)
        d1, d3, d4 = float(self.d[0]), float(self.d[2]), float(self.d[3])
        a2, a3 = float(self.a[1]), float(self.a[2])
        px, py, pz = tt[0, 3], tt[1, 3], tt[2, 3] - d1
        rho = math.hypot(px, py)
        if rho < abs(d3) - 1e-12:
            return []
        if rho > 0:
            phi = math.atan2(py, px)
            off = math.asin(float(np.clip(d3 / rho, -1.0, 1.0)))
        else:
            # Shoulder singularity (no offset, the wrist on the base axis): q1 is free; keep it
            # at its reference, as the singular wrist keeps q4.
            phi, off = float(ref[0]), 0.0
        l3 = math.hypot(a3, d4)
        beta = math.atan2(d4, a3)
        sols: list[FloatArray] = []
        for q1 in (phi + off, phi + math.pi - off):
            u = px * math.cos(q1) + py * math.sin(q1)
            cpsi = (u * u + pz * pz - a2 * a2 - l3 * l3) / (2 * a2 * l3)
            if abs(cpsi) > 1 + 1e-12:
                continue
            for elbow in (1.0, -1.0):
                psi = elbow * math.acos(float(np.clip(cpsi, -1.0, 1.0)))
                q3 = psi - beta
                q2 = math.atan2(pz, u) - math.atan2(l3 * math.sin(psi), a2 + l3 * math.cos(psi))
                r03 = self._rotation03(np.array([q1]), np.array([q2]), np.array([q3]))[0]
                r36 = r03.T @ tt[:3, :3]
                for q4, q5, q6 in self._wrist_solutions(r36, float(ref[3])):
                    q = self._nearest_branch(np.array([q1, q2, q3, q4, q5, q6]), ref, margin)
                    if q is not None:
                        sols.append(q)
        return sols

    def _nearest_branch(self, q: FloatArray, ref: FloatArray, margin: float) -> FloatArray | None:
        """Each joint shifted by the multiple of 2π that puts it within limits less ``margin``
        (1e-9 rad of slack) nearest ``ref``; None when no shift fits a joint."""
        turn = 2 * math.pi
        out = np.empty(6)
        for i in range(6):
            lo, hi = self.qlim[i, 0] + margin - 1e-9, self.qlim[i, 1] - margin + 1e-9
            fits = range(math.ceil((lo - q[i]) / turn), math.floor((hi - q[i]) / turn) + 1)
            if not fits:
                return None
            # |q + k·2π − ref| is convex in k: the nearest shift that fits is the nearest
            # shift clipped into those that fit.
            k = min(max(round((ref[i] - q[i]) / turn), fits.start), fits.stop - 1)
            out[i] = q[i] + k * turn
        return out

    def joint_margin(self, q: ArrayLike) -> float:
        """How far ``q`` keeps from its nearest joint limit (rad; negative outside)."""
        qq = np.asarray(q, dtype=float).reshape(6)
        return float(min(np.min(qq - self.qlim[:, 0]), np.min(self.qlim[:, 1] - qq)))

    def solve(
        self, t: ArrayLike, q_ref: ArrayLike | None = None, margin: float = 0.0
    ) -> FloatArray | None:
        """The joint solution nearest ``q_ref`` among those keeping ``margin`` (rad) from every
        joint limit; None when there is none."""
        ref = self.q_ready if q_ref is None else np.asarray(q_ref, dtype=float)
        tt = np.asarray(t, dtype=float)
        sols = [q for q in self.ik_all(tt, ref, margin) if np.allclose(self.fk(q), tt, atol=1e-6)]
        if not sols:
            return None
        return min(sols, key=lambda q: float(np.sum((q - ref) ** 2)))

    def ik(self, t: ArrayLike, q_ref: ArrayLike | None = None) -> FloatArray:
        """The joint solution within limits nearest ``q_ref`` (default: the ready posture)."""
        q = self.solve(t, q_ref)
        if q is None:  # (a target that is no finite 4x4 transform raised in ik_all)
            p = np.asarray(t, dtype=float)[:3, 3]
            raise UnreachableError(
                "pose is outside the PUMA 560's reach or joint limits"
                f" (position {np.round(p, 4).tolist()} m)"
            )
        return q

    @kernels.fast_path(_margins_compiled)
    def reach_margins(self, rotations: ArrayLike, origins: ArrayLike) -> FloatArray:
        """The largest joint margin (rad) any solution keeps for each of ``F`` flange poses
        (rotations ``(F, 3, 3)``, origins ``(F, 3)``): the eight branches of :meth:`ik_all`,
        each joint wrapped by 2π to its best place in its range; ``-inf`` where the pose is out
        of reach. Vectorised over poses, without BLAS (einsum's own loops); compiled from
        :func:`reach_margins_loop` where the kernels are in use."""
        rot = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
        org = np.asarray(origins, dtype=float).reshape(-1, 3)
        d1, d3, d4 = float(self.d[0]), float(self.d[2]), float(self.d[3])
        a2, a3 = float(self.a[1]), float(self.a[2])
        px, py, pz = org[:, 0], org[:, 1], org[:, 2] - d1
        rho = np.hypot(px, py)
        phi = np.arctan2(py, px)
        with np.errstate(invalid="ignore", divide="ignore"):
            off = np.arcsin(np.clip(d3 / np.where(rho > 0, rho, np.inf), -1.0, 1.0))
        l3 = math.hypot(a3, d4)
        beta = math.atan2(d4, a3)
        # Branches on a second axis: shoulder (2) × elbow (2), then the wrist flip (2).
        q1 = np.stack([phi + off, phi + off, phi + math.pi - off, phi + math.pi - off], axis=1)
        elbow = np.array([1.0, -1.0, 1.0, -1.0])
        u = px[:, None] * np.cos(q1) + py[:, None] * np.sin(q1)
        cpsi = (u * u + (pz * pz)[:, None] - a2 * a2 - l3 * l3) / (2 * a2 * l3)
        ok = (np.abs(cpsi) <= 1 + 1e-12) & (rho >= abs(d3) - 1e-12)[:, None]
        psi = elbow * np.arccos(np.clip(cpsi, -1.0, 1.0))
        q3 = psi - beta
        q2 = np.arctan2(pz[:, None], u) - np.arctan2(l3 * np.sin(psi), a2 + l3 * np.cos(psi))
        r03 = self._rotation03(q1.ravel(), q2.ravel(), q3.ravel()).reshape(-1, 4, 3, 3)
        r36 = np.einsum("fbji,fjk->fbik", r03, rot)
        cb = np.clip(r36[..., 2, 2], -1.0, 1.0)
        sb = np.hypot(r36[..., 0, 2], r36[..., 1, 2])
        margin = np.minimum(
            np.minimum(self._wrapped_margin(0, q1), self._wrapped_margin(1, q2)),
            self._wrapped_margin(2, q3),
        )  # (F, 4)
        best = np.full(rot.shape[0], -np.inf)
        for sign in (1.0, -1.0):
            q4 = np.arctan2(sign * r36[..., 1, 2], sign * r36[..., 0, 2])
            q5 = -np.arctan2(sign * sb, cb)
            q6 = np.arctan2(sign * r36[..., 2, 1], -sign * r36[..., 2, 0])
            wrist = np.minimum(
                np.minimum(self._wrapped_margin(3, q4), self._wrapped_margin(4, q5)),
                self._wrapped_margin(5, q6),
            )
            both = np.where(ok, np.minimum(margin, wrist), -np.inf)
            best = np.maximum(best, both.max(axis=1))
        return best

    def _rotation03(self, q1: FloatArray, q2: FloatArray, q3: FloatArray) -> FloatArray:
        """The rotation of frame 3 in the base frame ``(F, 3, 3)`` (the DH product, batched)."""
        out = np.broadcast_to(np.eye(3), (q1.shape[0], 3, 3)).copy()
        for i, q in enumerate((q1, q2, q3)):
            ct, st = np.cos(q), np.sin(q)
            ca, sa = math.cos(float(self.alpha[i])), math.sin(float(self.alpha[i]))
            step = np.zeros((q.shape[0], 3, 3))
            step[:, 0, 0], step[:, 0, 1], step[:, 0, 2] = ct, -st * ca, st * sa
            step[:, 1, 0], step[:, 1, 1], step[:, 1, 2] = st, ct * ca, -ct * sa
            step[:, 2, 1], step[:, 2, 2] = sa, ca
            out = np.einsum("fij,fjk->fik", out, step)
        return np.asarray(out)

    def _wrapped_margin(self, i: int, q: FloatArray) -> FloatArray:
        """Joint ``i``'s best margin over the 2π shifts of ``q`` (negative: no shift fits)."""
        lo, hi = float(self.qlim[i, 0]), float(self.qlim[i, 1])
        turn = 2 * math.pi
        first = lo + np.mod(q - lo, turn)  # the lowest shift at or above lo
        best = np.where(first <= hi, np.minimum(first - lo, hi - first), -np.inf)
        second = first + turn
        best = np.where(second <= hi, np.maximum(best, np.minimum(second - lo, hi - second)), best)
        outside = -np.minimum(first - hi, lo + turn - first)  # first > hi: the gap to the range
        return np.asarray(np.where(first <= hi, best, outside))


@dataclass(frozen=True, eq=False)
class ArmBound:
    """The arm as it bounds the hand (docs/conventions.md, PUMA 560): the object in the world
    ``T_W_O``, the hand on the flange ``T_6_H`` and the joint margin (rad) a reachable hand
    frame must keep. A hand frame ``T_O_H`` is reachable when some IK solution of the flange pose
    ``T_W_O · T_O_H · T_6_H⁻¹`` keeps the margin from every joint limit."""

    arm: Puma560
    object_in_world: Transform
    hand_on_flange: Transform
    margin: float

    @classmethod
    def at_ready(
        cls, arm: Puma560, start_frame: Transform, hand_on_flange: Transform, margin: float
    ) -> ArmBound:
        """The object placed where the arm at its ready posture holds the hand at
        ``start_frame``."""
        flange = Transform.from_matrix(arm.fk(arm.q_ready))
        return cls(arm, flange @ hand_on_flange @ start_frame.inverse(), hand_on_flange, margin)

    def flange_pose(self, hand_frame: Transform) -> Transform:
        return self.object_in_world @ hand_frame @ self.hand_on_flange.inverse()

    def margin_of(self, hand_frame: Transform) -> float:
        """The largest joint margin (rad) an IK solution keeps at ``hand_frame`` (``-inf``:
        out of reach)."""
        return float(self.margins(hand_frame.rotation[None], hand_frame.translation[None])[0])

    def margins(self, rotations: ArrayLike, origins: ArrayLike) -> FloatArray:
        """:meth:`Puma560.reach_margins` of hand frames given as rotations ``(F, 3, 3)`` and
        origins ``(F, 3)`` in the object frame."""
        rot = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
        org = np.asarray(origins, dtype=float).reshape(-1, 3)
        w_rot, w_org, t_rot, t_org = self._frames
        # T_W_6 = T_W_O · (R, o) · T_H_6, batched without BLAS.
        r_wh = np.einsum("ij,fjk->fik", w_rot, rot)
        o_wh = np.einsum("ij,fj->fi", w_rot, org) + w_org
        r_w6 = np.einsum("fij,jk->fik", r_wh, t_rot)
        o_w6 = np.einsum("fij,j->fi", r_wh, t_org) + o_wh
        return self.arm.reach_margins(r_w6, o_w6)

    @functools.cached_property
    def _frames(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``T_W_O`` and ``T_H_6`` as rotation and origin arrays, worked out once."""
        tool = self.hand_on_flange.inverse()
        world = self.object_in_world
        return (
            np.asarray(world.rotation, dtype=float),
            np.asarray(world.translation, dtype=float),
            np.asarray(tool.rotation, dtype=float),
            np.asarray(tool.translation, dtype=float),
        )

    def reachable(self, rotations: ArrayLike, origins: ArrayLike) -> NDArray[np.bool_]:
        """``(F,)``: whether the arm reaches each hand frame with the margin."""
        return np.asarray(self.margins(rotations, origins) >= self.margin)

    def reaches(self, hand_frame: Transform) -> bool:
        return bool(self.reachable(hand_frame.rotation[None], hand_frame.translation[None])[0])

    def joints(self, hand_frame: Transform, q_ref: ArrayLike | None = None) -> FloatArray | None:
        """The IK solution nearest ``q_ref`` that keeps the margin, or None."""
        return self.arm.solve(self.flange_pose(hand_frame).matrix, q_ref, self.margin)


def reach_margins_loop(
    rot: NDArray[np.float64],
    org: NDArray[np.float64],
    d: NDArray[np.float64],
    a: NDArray[np.float64],
    alpha: NDArray[np.float64],
    qlim: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    """:meth:`Puma560.reach_margins` frame by frame, in plain scalar Python that numba compiles
    unchanged (:mod:`mansoc.domain._compiled`): the same branches, the same 2π wrapping."""
    d1, d3, d4 = d[0], d[2], d[3]
    a2, a3 = a[1], a[2]
    l3 = math.hypot(a3, d4)
    beta = math.atan2(d4, a3)
    turn = 2 * math.pi
    r03 = np.zeros((3, 3))
    step = np.zeros((3, 3))
    tmp = np.zeros((3, 3))
    r36 = np.zeros((3, 3))
    q = np.zeros(6)
    for f in range(rot.shape[0]):
        px, py, pz = org[f, 0], org[f, 1], org[f, 2] - d1
        rho = math.hypot(px, py)
        phi = math.atan2(py, px)
        best = -math.inf
        if rho >= abs(d3) - 1e-12:
            ratio = d3 / rho if rho > 0 else 0.0
            off = math.asin(min(1.0, max(-1.0, ratio)))
            for branch in range(8):
                q[0] = phi + off if branch < 4 else phi + math.pi - off
                elbow = 1.0 if (branch // 2) % 2 == 0 else -1.0
                sign = 1.0 if branch % 2 == 0 else -1.0
                u = px * math.cos(q[0]) + py * math.sin(q[0])
                cpsi = (u * u + pz * pz - a2 * a2 - l3 * l3) / (2 * a2 * l3)
                if abs(cpsi) > 1 + 1e-12:
                    continue
                psi = elbow * math.acos(min(1.0, max(-1.0, cpsi)))
                q[2] = psi - beta
                q[1] = math.atan2(pz, u) - math.atan2(l3 * math.sin(psi), a2 + l3 * math.cos(psi))
                _wrist_rotation(q, alpha, rot, f, r03, step, tmp, r36)
                cb = min(1.0, max(-1.0, r36[2, 2]))
                sb = math.hypot(r36[0, 2], r36[1, 2])
                q[3] = math.atan2(sign * r36[1, 2], sign * r36[0, 2])
                q[4] = -math.atan2(sign * sb, cb)
                q[5] = math.atan2(sign * r36[2, 1], -sign * r36[2, 0])
                margin = _joint_margin(q, qlim, turn)
                best = max(best, margin)
        out[f] = best


def _wrist_rotation(
    q: NDArray[np.float64],
    alpha: NDArray[np.float64],
    rot: NDArray[np.float64],
    f: int,
    r03: NDArray[np.float64],
    step: NDArray[np.float64],
    tmp: NDArray[np.float64],
    r36: NDArray[np.float64],
) -> None:
    """``R36 = R03ᵀ R`` of flange pose ``f`` into ``r36``: ``R03`` the DH rotations of joints
    1–3 (``q[:3]``), multiplied in order."""
    for i in range(3):
        for j in range(3):
            r03[i, j] = 1.0 if i == j else 0.0
    for jt in range(3):
        ct, st = math.cos(q[jt]), math.sin(q[jt])
        ca, sa = math.cos(alpha[jt]), math.sin(alpha[jt])
        step[0, 0], step[0, 1], step[0, 2] = ct, -st * ca, st * sa
        step[1, 0], step[1, 1], step[1, 2] = st, ct * ca, -ct * sa
        step[2, 0], step[2, 1], step[2, 2] = 0.0, sa, ca
        for i in range(3):
            for j in range(3):
                s = 0.0
                for kk in range(3):
                    s += r03[i, kk] * step[kk, j]
                tmp[i, j] = s
        for i in range(3):
            for j in range(3):
                r03[i, j] = tmp[i, j]
    for i in range(3):
        for j in range(3):
            s = 0.0
            for kk in range(3):
                s += r03[kk, i] * rot[f, kk, j]
            r36[i, j] = s


def _joint_margin(q: NDArray[np.float64], qlim: NDArray[np.float64], turn: float) -> float:
    """The smallest margin to its limits of any joint of ``q``, each wrapped by 2π to its
    best place in its range (negative: outside by that much)."""
    margin = math.inf
    for jt in range(6):
        lo, hi = qlim[jt, 0], qlim[jt, 1]
        first = lo + ((q[jt] - lo) % turn)
        if first > hi:
            m = -min(first - hi, lo + turn - first)
        else:
            m = min(first - lo, hi - first)
            second = first + turn
            if second <= hi:
                m = max(m, min(second - lo, hi - second))
        margin = min(margin, m)
    return margin


REACH_HELPERS = ("_wrist_rotation", "_joint_margin")
"""The functions :func:`reach_margins_loop` calls: the compiled path compiles them with it."""
