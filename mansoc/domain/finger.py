"""The Utah/MIT finger (docs/conventions.md, Finger, the paper's Finger Model).

Four revolute joints in the finger's base frame F: abduction ``θ0`` about ``z_F``, then three
parallel flexion joints ``θ1..θ3`` whose axes are perpendicular to the finger plane (spanned by
``e_r = (cos θ0, sin θ0, 0)`` and ``z_F``). Positive flexion curls the finger toward ``+z_F``,
the palm's grasping side. With absolute link angles ``φ1 = θ1``, ``φ2 = θ1 + θ2``,
``φ3 = θ1 + θ2 + θ3`` and an offset ``a0`` from the abduction axis to the first flexion axis::

    r = a0 + Σ L_k cos φ_k,   h = Σ L_k sin φ_k,   p = (r cos θ0, r sin θ0, h)

The Jacobian is ``3 × 4``. Its SVD ``J = U Σ Vᵀ`` gives the principally conditioned axes
``σ_i u_i``. The raised-cosine joint-limit weight ``W(θ) = (cos(π s) + 1)/2`` for
``s = Σ ((θ_i − θ_nom,i)/(θ_max,i − θ_min,i))² ≤ 1`` (0 beyond, where the bare cosine would rise
again) weights them, and the weighted manipulability index is ``Π_i W σ_i``.

Everything broadcasts over leading axes of ``θ`` (shape ``(..., 4)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mansoc.domain.geometry import as_vector

__all__ = ["FingerModel", "IKResult"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class IKResult:
    """A joint solution for a fingertip target and how well it reaches it."""

    joints: FloatArray
    residual: float
    converged: bool


@dataclass(frozen=True, eq=False)
class FingerModel:
    """Kinematic model of one Utah/MIT finger.

    ``links`` is ``(L1, L2, L3)`` in metres (proximal, medial, distal to the fingertip),
    ``abduction_offset`` is ``a0``; joint ranges and the nominal posture are in radians.
    """

    links: FloatArray
    abduction_offset: float
    joint_min: FloatArray
    joint_max: FloatArray
    joint_nominal: FloatArray

    def __post_init__(self) -> None:
        links = as_vector(self.links, 3)
        lo, hi = as_vector(self.joint_min, 4), as_vector(self.joint_max, 4)
        nom = as_vector(self.joint_nominal, 4)
        if np.any(links <= 0) or not np.all(np.isfinite(links)):
            raise ValueError("finger link lengths must be positive and finite")
        if np.any(hi <= lo):
            raise ValueError("every joint range needs joint_max > joint_min")
        if np.any(nom < lo) or np.any(nom > hi):
            raise ValueError("nominal joint angles must lie within the joint ranges")
        if not math.isfinite(self.abduction_offset) or self.abduction_offset < 0:
            raise ValueError("abduction offset must be finite and non-negative")
        for name, value in (("links", links), ("joint_min", lo), ("joint_max", hi)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "joint_nominal", nom)

    @property
    def reach(self) -> float:
        return float(self.abduction_offset + self.links.sum())

    def fingerprint(self) -> dict[str, Any]:
        """Every number the kinematics depend on (the workspace cache is keyed on it)."""
        return {
            "links": [float(x) for x in self.links],
            "abduction_offset": float(self.abduction_offset),
            "joint_min": [float(x) for x in self.joint_min],
            "joint_max": [float(x) for x in self.joint_max],
            "joint_nominal": [float(x) for x in self.joint_nominal],
        }

    # -- kinematics ---------------------------------------------------------------------------
    def _planar(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Absolute link angles φ (..., 3), radial distance r and height h."""
        phi = np.cumsum(theta[..., 1:], axis=-1)
        r = self.abduction_offset + np.sum(self.links * np.cos(phi), axis=-1)
        h = np.sum(self.links * np.sin(phi), axis=-1)
        return phi, r, h

    def fk(self, theta: ArrayLike) -> FloatArray:
        """Fingertip position ``(..., 3)`` in the finger base frame."""
        th = np.asarray(theta, dtype=float)
        _, r, h = self._planar(th)
        return np.stack([r * np.cos(th[..., 0]), r * np.sin(th[..., 0]), h], axis=-1)

    def joint_points(self, theta: ArrayLike) -> FloatArray:
        """Base, the three flexion axes and the fingertip ``(..., 5, 3)``, for drawing."""
        th = np.asarray(theta, dtype=float)
        phi = np.cumsum(th[..., 1:], axis=-1)
        r_steps = np.concatenate(
            [
                np.zeros((*th.shape[:-1], 1)),
                np.full((*th.shape[:-1], 1), self.abduction_offset),
                self.links * np.cos(phi),
            ],
            axis=-1,
        )
        h_steps = np.concatenate([np.zeros((*th.shape[:-1], 2)), self.links * np.sin(phi)], axis=-1)
        r, h = np.cumsum(r_steps, axis=-1), np.cumsum(h_steps, axis=-1)
        c, s = np.cos(th[..., :1]), np.sin(th[..., :1])
        return np.stack([r * c, r * s, h], axis=-1)

    def distal_direction(self, theta: ArrayLike) -> FloatArray:
        """Unit vector along the last phalange, toward the fingertip ``(..., 3)``."""
        th = np.asarray(theta, dtype=float)
        phi3 = np.sum(th[..., 1:], axis=-1)
        return np.stack(
            [np.cos(phi3) * np.cos(th[..., 0]), np.cos(phi3) * np.sin(th[..., 0]), np.sin(phi3)],
            axis=-1,
        )

    def jacobian(self, theta: ArrayLike) -> FloatArray:
        """``∂p/∂θ``, shape ``(..., 3, 4)``."""
        return self.tip_and_jacobian_many(theta)[1]

    def tip_and_jacobian_many(self, theta: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``fk`` ``(..., 3)`` and ``jacobian`` ``(..., 3, 4)`` from one set of sines and
        cosines (the Newton loop needs both at every step)."""
        th = np.asarray(theta, dtype=float)
        phi = th[..., 1:].cumsum(-1)
        lc = self.links * np.cos(phi)
        ls = self.links * np.sin(phi)
        # Joint j moves every link from j on: reverse cumulative sums; the first of them are the
        # tip's radial distance (less the abduction offset) and height.
        dh = lc[..., ::-1].cumsum(-1)[..., ::-1]
        dr = ls[..., ::-1].cumsum(-1)[..., ::-1]  # −∂r/∂θ_j
        r = self.abduction_offset + dh[..., 0]
        c0, s0 = np.cos(th[..., 0]), np.sin(th[..., 0])
        out = np.empty((*th.shape[:-1], 3, 4))
        out[..., 0, 0] = -r * s0
        out[..., 1, 0] = r * c0
        out[..., 2, 0] = 0.0
        out[..., 0, 1:] = dr * -c0[..., None]
        out[..., 1, 1:] = dr * -s0[..., None]
        out[..., 2, 1:] = dh
        tip = np.empty((*th.shape[:-1], 3))
        tip[..., 0] = r * c0
        tip[..., 1] = r * s0
        tip[..., 2] = dr[..., 0]
        return tip, out

    # -- conditioning -------------------------------------------------------------------------
    def strain(self, theta: ArrayLike) -> FloatArray:
        """``s = Σ ((θ_i − θ_nom,i)/(θ_max,i − θ_min,i))²``, the hypothetical strain energy."""
        th = np.asarray(theta, dtype=float)
        span = self.joint_max - self.joint_min
        return np.asarray(np.sum(((th - self.joint_nominal) / span) ** 2, axis=-1), dtype=float)

    def joint_limit_weight(self, theta: ArrayLike) -> FloatArray:
        """Raised-cosine weight: ``(cos(π s) + 1)/2`` for ``s ≤ 1``, 0 beyond."""
        s = self.strain(theta)
        return np.where(s <= 1.0, (np.cos(np.pi * np.minimum(s, 1.0)) + 1.0) / 2.0, 0.0)

    def pcas(self, theta: ArrayLike) -> FloatArray:
        """Principally conditioned axes ``σ_i u_i`` as columns ``(..., 3, 3)``."""
        u, s, _ = np.linalg.svd(self.jacobian(theta))
        return np.asarray(u * s[..., None, :], dtype=float)

    def weighted_pcas(self, theta: ArrayLike) -> FloatArray:
        """PCAs scaled by the joint-limit weight, columns ``(..., 3, 3)``."""
        return np.asarray(self.pcas(theta) * self.joint_limit_weight(theta)[..., None, None])

    def manipulability(self, theta: ArrayLike) -> FloatArray:
        """Yoshikawa's index ``Π σ_i`` (from the singular values: no round-off at singularities)."""
        s = np.linalg.svd(self.jacobian(theta), compute_uv=False)
        return np.asarray(np.prod(s, axis=-1), dtype=float)

    def weighted_index(self, theta: ArrayLike) -> FloatArray:
        """The weighted manipulability index ``Π_i (W σ_i) = W³ Π σ_i``."""
        return np.asarray(self.joint_limit_weight(theta) ** 3 * self.manipulability(theta))

    def within_limits(self, theta: ArrayLike, tol: float = 1e-9) -> FloatArray:
        th = np.asarray(theta, dtype=float)
        return np.asarray(
            np.all((th >= self.joint_min - tol) & (th <= self.joint_max + tol), axis=-1)
        )

    def clip(self, theta: ArrayLike) -> FloatArray:
        return np.asarray(np.clip(theta, self.joint_min, self.joint_max), dtype=float)

    def tip_and_jacobian(self, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``fk`` and ``jacobian`` of one posture ``(4,)`` at once, in plain floats: the inner
        loop of inverse kinematics, where numpy's per-call overhead would dominate."""
        t0, t1, t2, t3 = (float(x) for x in theta)
        l1, l2, l3 = (float(x) for x in self.links)
        p1, p2, p3 = t1, t1 + t2, t1 + t2 + t3
        c1, c2, c3 = l1 * math.cos(p1), l2 * math.cos(p2), l3 * math.cos(p3)
        s1, s2, s3 = l1 * math.sin(p1), l2 * math.sin(p2), l3 * math.sin(p3)
        r = self.abduction_offset + c1 + c2 + c3
        h = s1 + s2 + s3
        ca, sa = math.cos(t0), math.sin(t0)
        dr = (-(s1 + s2 + s3), -(s2 + s3), -s3)
        dh = (c1 + c2 + c3, c2 + c3, c3)
        tip = np.array([r * ca, r * sa, h])
        jac = np.array(
            [
                [-r * sa, dr[0] * ca, dr[1] * ca, dr[2] * ca],
                [r * ca, dr[0] * sa, dr[1] * sa, dr[2] * sa],
                [0.0, dh[0], dh[1], dh[2]],
            ]
        )
        return tip, jac

    # -- inverse kinematics -------------------------------------------------------------------
    def refine_many(
        self, targets: ArrayLike, seeds: ArrayLike, *, steps: int = 8, tol: float = 1e-7
    ) -> tuple[FloatArray, FloatArray]:
        """:meth:`refine` for ``N`` targets ``(N, 3)`` from seeds ``(N, 4)`` at once.

        Returns the joints ``(N, 4)`` and residuals ``(N,)``; a row stops once within ``tol``,
        exactly as the one-target version does.
        """
        goal = np.asarray(targets, dtype=float).reshape(-1, 3)
        theta = self.clip(np.asarray(seeds, dtype=float).reshape(-1, 4))
        tip, jac = self.tip_and_jacobian_many(theta)
        err = goal - tip
        damping = 1e-10 * np.eye(3)
        for _ in range(steps):
            active = np.sqrt(np.einsum("ni,ni->n", err, err)) >= tol
            if not active.any():
                break
            everyone = bool(active.all())
            j = jac if everyone else jac[active]
            e = err if everyone else err[active]
            jt = np.swapaxes(j, -1, -2)
            th = theta if everyone else theta[active]
            th = self.clip(th + (jt @ np.linalg.solve(j @ jt + damping, e[..., None]))[..., 0])
            t, jn = self.tip_and_jacobian_many(th)
            if everyone:
                theta, jac, err = th, jn, goal - t
            else:
                theta[active], jac[active], err[active] = th, jn, goal[active] - t
        return theta, np.linalg.norm(err, axis=1)

    def refine(
        self, target: ArrayLike, seed: ArrayLike, *, steps: int = 8, tol: float = 1e-7
    ) -> IKResult:
        """Newton steps ``θ ← θ + J⁺ (p* − p(θ))`` from ``seed``, kept within the joint ranges."""
        goal = as_vector(target)
        theta = self.clip(np.asarray(seed, dtype=float))
        tip, j = self.tip_and_jacobian(theta)
        err = goal - tip
        damping = 1e-10 * np.eye(3)
        for _ in range(steps):
            if float(np.linalg.norm(err)) < tol:
                break
            # Damped least squares keeps the step bounded near singular postures.
            theta = self.clip(theta + j.T @ np.linalg.solve(j @ j.T + damping, err))
            tip, j = self.tip_and_jacobian(theta)
            err = goal - tip
        residual = float(np.linalg.norm(err))
        return IKResult(theta, residual, residual < max(tol, 1e-6))
