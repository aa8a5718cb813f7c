"""Objects as parametric surfaces (DESIGN.md §3.1).

Every shape maps surface coordinates ``(u, v)`` to a :class:`SurfaceFrame`: the point ``p``, the
inward unit normal ``n``, the tangent frame ``t1 = ∂p/∂u`` normalised and ``t2`` completing it,
and the analytic derivatives of all four with respect to ``u`` and ``v``. The derivatives are
what the Object Prerogative needs for the derivative wrench systems of the paper's Figure 2(b).

All methods broadcast over arrays of ``u`` and ``v``: a frame's fields have shape ``(..., 3)``.
Shapes are frozen dataclasses in the object frame O (centre of mass at the origin, z along a
cylinder's axis). ``inflated(clearance)`` gives the virtual object the planner works against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mansoc.errors import ModelError

__all__ = ["Cylinder", "Sphere", "Surface", "SurfaceFrame"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SurfaceFrame:
    """Point, inward normal, tangents and their u/v derivatives at surface coordinates."""

    p: FloatArray
    n: FloatArray
    t1: FloatArray
    t2: FloatArray
    p_u: FloatArray
    p_v: FloatArray
    n_u: FloatArray
    n_v: FloatArray
    t1_u: FloatArray
    t1_v: FloatArray
    t2_u: FloatArray
    t2_v: FloatArray


@runtime_checkable
class Surface(Protocol):
    """The surface protocol every object shape implements."""

    @property
    def shape_name(self) -> str: ...

    @property
    def characteristic_radius(self) -> float: ...

    def frame(self, u: ArrayLike, v: ArrayLike) -> SurfaceFrame: ...

    def clamp(self, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray]: ...

    def v_range(self) -> tuple[float, float]: ...

    def signed_distance(self, points: ArrayLike) -> FloatArray: ...

    def inflated(self, clearance: float) -> Surface: ...


def _stack(*components: FloatArray) -> FloatArray:
    """Components of one shape (the frames build them so) as the last axis, filled in place:
    np.stack with its shape bookkeeping costs several times more on these small arrays."""
    out = np.empty((*components[0].shape, len(components)))
    for i, c in enumerate(components):
        out[..., i] = c
    return out


def _require_positive(what: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ModelError(f"{what} must be a positive finite number")


def _wrap(u: FloatArray) -> FloatArray:
    return np.asarray((u + math.pi) % (2 * math.pi) - math.pi, dtype=float)


@dataclass(frozen=True)
class Cylinder:
    """A circular cylinder about z; ``length=None`` is the paper's infinite cylinder.

    u is the angle about z, v the height. Only the lateral surface carries contacts; a finite
    cylinder's caps bound ``v`` to ``[-length/2, length/2]`` and count in ``signed_distance``.
    """

    radius: float
    length: float | None = None

    def __post_init__(self) -> None:
        _require_positive("cylinder radius", self.radius)
        if self.length is not None:
            _require_positive("cylinder length", self.length)

    @property
    def shape_name(self) -> Literal["cylinder"]:
        return "cylinder"

    @property
    def characteristic_radius(self) -> float:
        return self.radius

    def frame(self, u: ArrayLike, v: ArrayLike) -> SurfaceFrame:
        u_ = np.asarray(u, dtype=float)
        v_ = np.asarray(v, dtype=float)
        c, s = np.cos(u_), np.sin(u_)
        zero = np.zeros(np.broadcast(u_, v_).shape)
        one = zero + 1.0
        c, s = c + zero, s + zero
        r = self.radius
        return SurfaceFrame(
            p=_stack(r * c, r * s, v_ + zero),
            n=_stack(-c, -s, zero),
            t1=_stack(-s, c, zero),
            t2=_stack(zero, zero, one),
            p_u=_stack(-r * s, r * c, zero),
            p_v=_stack(zero, zero, one),
            n_u=_stack(s, -c, zero),
            n_v=_stack(zero, zero, zero),
            t1_u=_stack(-c, -s, zero),
            t1_v=_stack(zero, zero, zero),
            t2_u=_stack(zero, zero, zero),
            t2_v=_stack(zero, zero, zero),
        )

    def v_range(self) -> tuple[float, float]:
        if self.length is None:
            return (-math.inf, math.inf)
        return (-self.length / 2, self.length / 2)

    def clamp(self, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray]:
        lo, hi = self.v_range()
        return _wrap(np.asarray(u, dtype=float)), np.clip(np.asarray(v, dtype=float), lo, hi)

    def signed_distance(self, points: ArrayLike) -> FloatArray:
        p = np.asarray(points, dtype=float)
        radial = np.hypot(p[..., 0], p[..., 1]) - self.radius
        if self.length is None:
            return np.asarray(radial, dtype=float)
        axial = np.abs(p[..., 2]) - self.length / 2
        outside = np.hypot(np.maximum(radial, 0), np.maximum(axial, 0))
        return np.asarray(outside + np.minimum(np.maximum(radial, axial), 0), dtype=float)

    def inflated(self, clearance: float) -> Cylinder:
        length = None if self.length is None else self.length + 2 * clearance
        return Cylinder(self.radius + clearance, length)


@dataclass(frozen=True)
class Sphere:
    """A sphere of radius R; u is longitude, v latitude (v = ±π/2 at the poles).

    ``t1`` is the analytic east direction ``(-sin u, cos u, 0)``, which stays defined at the
    poles where ``∂p/∂u`` vanishes.
    """

    radius: float

    def __post_init__(self) -> None:
        _require_positive("sphere radius", self.radius)

    @property
    def shape_name(self) -> Literal["sphere"]:
        return "sphere"

    @property
    def characteristic_radius(self) -> float:
        return self.radius

    def frame(self, u: ArrayLike, v: ArrayLike) -> SurfaceFrame:
        u_ = np.asarray(u, dtype=float)
        v_ = np.asarray(v, dtype=float)
        zero = np.zeros(np.broadcast(u_, v_).shape)
        cu, su = np.cos(u_) + zero, np.sin(u_) + zero
        cv, sv = np.cos(v_) + zero, np.sin(v_) + zero
        r = self.radius
        radial = _stack(cv * cu, cv * su, sv)
        radial_u = _stack(-cv * su, cv * cu, zero)
        radial_v = _stack(-sv * cu, -sv * su, cv)
        t2 = radial_v
        return SurfaceFrame(
            p=r * radial,
            n=-radial,
            t1=_stack(-su, cu, zero),
            t2=t2,
            p_u=r * radial_u,
            p_v=r * radial_v,
            n_u=-radial_u,
            n_v=-radial_v,
            t1_u=_stack(-cu, -su, zero),
            t1_v=_stack(zero, zero, zero),
            t2_u=_stack(sv * su, -sv * cu, zero),
            t2_v=-radial,
        )

    def v_range(self) -> tuple[float, float]:
        return (-math.pi / 2, math.pi / 2)

    def clamp(self, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray]:
        return _wrap(np.asarray(u, dtype=float)), np.clip(
            np.asarray(v, dtype=float), -math.pi / 2, math.pi / 2
        )

    def signed_distance(self, points: ArrayLike) -> FloatArray:
        p = np.asarray(points, dtype=float)
        return np.asarray(np.linalg.norm(p, axis=-1) - self.radius, dtype=float)

    def inflated(self, clearance: float) -> Sphere:
        return Sphere(self.radius + clearance)
