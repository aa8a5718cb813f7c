"""Contact models and contact wrenches (the paper's Figure 2).

Conventions: docs/conventions.md, Contacts and wrenches.

A point contact with friction transmits a unit normal force ``F1 = n`` and, independently, the
maximal forces ``F1 ± μ t1`` and ``F1 ± μ t2``: five force columns per contact. Each force ``f``
applied at ``p`` is a wrench ``w = [f ; (p − c) × f / ρ]`` about the centre of mass ``c``, with the
object's torque scale ``ρ`` making torques commensurate with forces. A contact system of ``k``
contacts stacks these into the ``6 × 5k`` matrix ``W``; its orthonormal wrench basis is the set of
left singular vectors with ``σ_i > 1e-9 σ_max``.

The derivative wrench systems ``∂w/∂u``, ``∂w/∂v`` follow analytically from the surface frame
derivatives. Arrays: a contact's wrenches have shape ``(6, m)`` (``m`` columns of its model), a
system's ``(k, 6, m)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mansoc.domain import _bindings, kernels
from mansoc.domain.geometry import cross
from mansoc.domain.objects import SurfaceFrame

__all__ = [
    "RANK_TOLERANCE",
    "ContactModel",
    "Frictionless",
    "PointContactWithFriction",
    "contact_wrench_derivatives",
    "contact_wrenches",
    "wrench_basis",
    "wrench_matrix",
    "wrenches_of_forces",
]

FloatArray = NDArray[np.float64]

RANK_TOLERANCE = 1e-9
"""Singular values below this fraction of the largest do not count toward the rank."""


@runtime_checkable
class ContactModel(Protocol):
    """Which forces a contact can apply, given the surface frame at the contact."""

    @property
    def name(self) -> str: ...

    @property
    def n_columns(self) -> int: ...

    @property
    def friction(self) -> float:
        """The coefficient of friction μ (0: frictionless)."""
        ...

    @property
    def edge_columns(self) -> tuple[int, ...]:
        """Columns spanning the friction cone's pyramid (used for Ferrari–Canny)."""
        ...

    def forces(self, frame: SurfaceFrame) -> FloatArray:
        """Force columns, shape ``(..., m, 3)``."""
        ...

    def force_derivatives(self, frame: SurfaceFrame) -> tuple[FloatArray, FloatArray]:
        """``∂f/∂u`` and ``∂f/∂v`` of the force columns, each ``(..., m, 3)``."""
        ...


@dataclass(frozen=True)
class PointContactWithFriction:
    """The paper's model: ``[n, n + μ t1, n − μ t1, n + μ t2, n − μ t2]``."""

    friction: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.friction) and self.friction >= 0):
            raise ValueError("friction coefficient must be finite and non-negative")

    @property
    def name(self) -> str:
        return "point_with_friction"

    @property
    def n_columns(self) -> int:
        return 5

    @property
    def edge_columns(self) -> tuple[int, ...]:
        return (1, 2, 3, 4)

    def _combine(self, n: FloatArray, t1: FloatArray, t2: FloatArray) -> FloatArray:
        mu = self.friction
        out = np.empty((*n.shape[:-1], 5, 3))  # filled in place: cheaper than np.stack here
        out[..., 0, :] = n
        out[..., 1, :] = n + mu * t1
        out[..., 2, :] = n - mu * t1
        out[..., 3, :] = n + mu * t2
        out[..., 4, :] = n - mu * t2
        return out

    def forces(self, frame: SurfaceFrame) -> FloatArray:
        return self._combine(frame.n, frame.t1, frame.t2)

    def force_derivatives(self, frame: SurfaceFrame) -> tuple[FloatArray, FloatArray]:
        return (
            self._combine(frame.n_u, frame.t1_u, frame.t2_u),
            self._combine(frame.n_v, frame.t1_v, frame.t2_v),
        )


@dataclass(frozen=True)
class Frictionless:
    """A frictionless point contact: the unit normal force alone."""

    @property
    def name(self) -> str:
        return "frictionless"

    @property
    def n_columns(self) -> int:
        return 1

    @property
    def friction(self) -> float:
        return 0.0

    @property
    def edge_columns(self) -> tuple[int, ...]:
        return (0,)

    def forces(self, frame: SurfaceFrame) -> FloatArray:
        return frame.n[..., None, :]

    def force_derivatives(self, frame: SurfaceFrame) -> tuple[FloatArray, FloatArray]:
        return frame.n_u[..., None, :], frame.n_v[..., None, :]


def _wrenches_compiled(
    forces: FloatArray, points: FloatArray, torque_scale: float, center: ArrayLike = (0, 0, 0)
) -> FloatArray | kernels.Declined:
    f, p = np.asarray(forces), np.asarray(points)
    if f.ndim != 3 or p.shape != (f.shape[0], 3) or f.shape[2] != 3:
        return kernels.DECLINED  # the kernel takes k contacts' (k, m, 3) forces
    return _bindings.wrenches_of_forces(f, p, float(torque_scale), np.asarray(center, dtype=float))


@kernels.fast_path(_wrenches_compiled)
def wrenches_of_forces(
    forces: FloatArray, points: FloatArray, torque_scale: float, center: ArrayLike = (0, 0, 0)
) -> FloatArray:
    """Wrenches ``[f ; (p − c) × f / ρ]`` of forces ``(..., m, 3)`` at points ``(..., 3)``.

    Returns ``(..., 6, m)``: one wrench column per force. Compiled for ``(k, m, 3)`` forces as
    ``_compiled.wrenches_of_forces`` (the same operations: bit for bit).
    """
    arm = np.asarray(points, dtype=float) - np.asarray(center, dtype=float)
    return _stack_wrenches(forces, cross(arm[..., None, :], forces) / torque_scale)


def _stack_wrenches(forces: FloatArray, torques: FloatArray) -> FloatArray:
    """Force and torque rows ``(..., m, 3)`` each, as wrench columns ``(..., 6, m)``."""
    out = np.empty((*forces.shape[:-2], 6, forces.shape[-2]))
    out[..., :3, :] = np.swapaxes(forces, -1, -2)
    out[..., 3:, :] = np.swapaxes(torques, -1, -2)
    return out


def contact_wrenches(
    frame: SurfaceFrame,
    model: ContactModel,
    torque_scale: float,
    center: ArrayLike = (0, 0, 0),
) -> FloatArray:
    """The contact wrench columns at ``frame``: shape ``(..., 6, m)``."""
    return wrenches_of_forces(model.forces(frame), frame.p, torque_scale, center)


def contact_wrench_derivatives(
    frame: SurfaceFrame,
    model: ContactModel,
    torque_scale: float,
    center: ArrayLike = (0, 0, 0),
) -> tuple[FloatArray, FloatArray]:
    """The derivative wrench systems ``∂w/∂u`` and ``∂w/∂v``, each ``(..., 6, m)``.

    ``∂w/∂u = [∂f/∂u ; (∂p/∂u × f + (p − c) × ∂f/∂u) / ρ]`` and likewise for v.
    """
    f = model.forces(frame)
    f_u, f_v = model.force_derivatives(frame)
    arm = np.asarray(frame.p, dtype=float) - np.asarray(center, dtype=float)

    def derivative(f_d: FloatArray, p_d: FloatArray) -> FloatArray:
        torque = (cross(p_d[..., None, :], f) + cross(arm[..., None, :], f_d)) / torque_scale
        return _stack_wrenches(f_d, torque)

    return derivative(f_u, frame.p_u), derivative(f_v, frame.p_v)


def wrench_matrix(wrenches: FloatArray) -> FloatArray:
    """The contact system matrix ``W`` (``6 × m·k``) from per-contact wrenches ``(k, 6, m)``."""
    w = np.asarray(wrenches, dtype=float)
    if w.ndim == 2:
        return w
    return np.asarray(np.moveaxis(w, 0, 1).reshape(6, -1), dtype=float)


def wrench_basis(w_matrix: FloatArray) -> FloatArray:
    """Orthonormal basis ``(6, r)`` of the span of ``W``: left singular vectors, σ > 1e-9 σ_max."""
    w = np.asarray(w_matrix, dtype=float)
    u, s, _ = np.linalg.svd(w, full_matrices=False)
    # No column, or all zero: nothing is kept (s > 0 fails everywhere), a (6, 0) basis.
    keep = s > RANK_TOLERANCE * s.max(initial=0.0)
    return np.asarray(u[:, keep], dtype=float)
