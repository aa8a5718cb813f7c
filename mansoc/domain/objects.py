"""Objects as parametric surfaces (docs/conventions.md, Surfaces).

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
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mansoc.errors import ModelError

__all__ = ["SHAPES", "Cylinder", "KernelShape", "Sphere", "Surface", "SurfaceFrame", "surface_from"]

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


class KernelShape(NamedTuple):
    """A surface as the compiled kernels know it (:mod:`mansoc.domain.kernels`): the shape's
    name and its parameters."""

    name: str
    radius: float
    half_length: float = 0.0  # a cylinder's; inf when infinite


@runtime_checkable
class Surface(Protocol):
    """The surface protocol every object shape implements."""

    @property
    def shape_name(self) -> str: ...

    @property
    def parameters(self) -> dict[str, float]:
        """The shape's dimensions by name (m), as the hand proxy and the scene take them."""
        ...

    @property
    def kernel_shape(self) -> KernelShape | None:
        """How the compiled kernels know this shape; None: they do not (numpy serves)."""
        ...

    @property
    def characteristic_radius(self) -> float: ...

    def frame(self, u: ArrayLike, v: ArrayLike) -> SurfaceFrame: ...

    def clamp(self, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray]: ...

    def v_range(self) -> tuple[float, float]: ...

    def signed_distance(self, points: ArrayLike) -> FloatArray: ...

    def closest(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The surface coordinates (u, v) of the contact-bearing surface's closest point to
        each of ``points`` (object frame, m)."""
        ...

    def inflated(self, clearance: float) -> Surface: ...


def _frame_block(shape: tuple[int, ...]) -> SurfaceFrame:
    """A frame of zeros whose twelve fields are views of one block, for a shape to fill in
    place: separate arrays stacked component by component cost several times more on these
    small arrays, and most components of the shapes here are 0."""
    block = np.zeros((12, *shape, 3))
    return SurfaceFrame(*block)


def _require_positive(what: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ModelError(f"{what} must be a positive finite number")


def _clip(v: FloatArray, lo: float, hi: float) -> FloatArray:
    """``np.clip`` of ``v`` to ``[lo, hi]`` (the same values; a third of its cost on the few
    sites a line-search candidate has)."""
    return np.asarray(np.minimum(np.maximum(v, lo), hi), dtype=float)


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

    @property
    def parameters(self) -> dict[str, float]:
        out = {"radius": self.radius}
        if self.length is not None:
            out["length"] = self.length
        return out

    @property
    def kernel_shape(self) -> KernelShape:
        half = math.inf if self.length is None else self.length / 2
        return KernelShape("cylinder", self.radius, half)

    def frame(self, u: ArrayLike, v: ArrayLike) -> SurfaceFrame:
        u_ = np.asarray(u, dtype=float)
        v_ = np.asarray(v, dtype=float)
        c, s = np.cos(u_), np.sin(u_)
        r = self.radius
        f = _frame_block(np.broadcast(u_, v_).shape)
        f.p[..., 0], f.p[..., 1], f.p[..., 2] = r * c, r * s, v_
        f.n[..., 0], f.n[..., 1] = -c, -s
        f.t1[..., 0], f.t1[..., 1] = -s, c
        f.t2[..., 2] = 1.0
        f.p_u[..., 0], f.p_u[..., 1] = -r * s, r * c
        f.p_v[..., 2] = 1.0
        f.n_u[..., 0], f.n_u[..., 1] = s, -c
        f.t1_u[..., 0], f.t1_u[..., 1] = -c, -s
        return f

    def v_range(self) -> tuple[float, float]:
        if self.length is None:
            return (-math.inf, math.inf)
        return (-self.length / 2, self.length / 2)

    def clamp(self, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray]:
        lo, hi = self.v_range()
        return _wrap(np.asarray(u, dtype=float)), _clip(np.asarray(v, dtype=float), lo, hi)

    def signed_distance(self, points: ArrayLike) -> FloatArray:
        p = np.asarray(points, dtype=float)
        radial = np.hypot(p[..., 0], p[..., 1]) - self.radius
        if self.length is None:
            return np.asarray(radial, dtype=float)
        axial = np.abs(p[..., 2]) - self.length / 2
        outside = np.hypot(np.maximum(radial, 0), np.maximum(axial, 0))
        return np.asarray(outside + np.minimum(np.maximum(radial, axial), 0), dtype=float)

    def closest(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        p = np.asarray(points, dtype=float)
        return self.clamp(np.arctan2(p[..., 1], p[..., 0]), p[..., 2])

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

    @property
    def parameters(self) -> dict[str, float]:
        return {"radius": self.radius}

    @property
    def kernel_shape(self) -> KernelShape:
        return KernelShape("sphere", self.radius)

    def frame(self, u: ArrayLike, v: ArrayLike) -> SurfaceFrame:
        u_ = np.asarray(u, dtype=float)
        v_ = np.asarray(v, dtype=float)
        cu, su = np.cos(u_), np.sin(u_)
        cv, sv = np.cos(v_), np.sin(v_)
        r = self.radius
        f = _frame_block(np.broadcast(u_, v_).shape)
        x, y = cv * cu, cv * su  # the radial direction (x, y, sv)
        xu, yu = -cv * su, cv * cu  # ∂/∂u (xu, yu, 0)
        xv, yv = -sv * cu, -sv * su  # ∂/∂v (xv, yv, cv)
        f.p[..., 0], f.p[..., 1], f.p[..., 2] = r * x, r * y, r * sv
        f.n[..., 0], f.n[..., 1], f.n[..., 2] = -x, -y, -sv
        f.t1[..., 0], f.t1[..., 1] = -su, cu
        f.t2[..., 0], f.t2[..., 1], f.t2[..., 2] = xv, yv, cv
        f.p_u[..., 0], f.p_u[..., 1] = r * xu, r * yu
        f.p_v[..., 0], f.p_v[..., 1], f.p_v[..., 2] = r * xv, r * yv, r * cv
        f.n_u[..., 0], f.n_u[..., 1] = -xu, -yu
        f.n_v[..., 0], f.n_v[..., 1], f.n_v[..., 2] = -xv, -yv, -cv
        f.t1_u[..., 0], f.t1_u[..., 1] = -cu, -su
        f.t2_u[..., 0], f.t2_u[..., 1] = sv * su, -sv * cu
        f.t2_v[..., 0], f.t2_v[..., 1], f.t2_v[..., 2] = -x, -y, -sv
        return f

    def v_range(self) -> tuple[float, float]:
        return (-math.pi / 2, math.pi / 2)

    def clamp(self, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray]:
        return _wrap(np.asarray(u, dtype=float)), _clip(
            np.asarray(v, dtype=float), -math.pi / 2, math.pi / 2
        )

    def signed_distance(self, points: ArrayLike) -> FloatArray:
        p = np.asarray(points, dtype=float)
        return np.asarray(np.linalg.norm(p, axis=-1) - self.radius, dtype=float)

    def closest(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        p = np.asarray(points, dtype=float)
        lon = np.arctan2(p[..., 1], p[..., 0])
        return self.clamp(lon, np.arctan2(p[..., 2], np.hypot(p[..., 0], p[..., 1])))

    def inflated(self, clearance: float) -> Sphere:
        return Sphere(self.radius + clearance)


SHAPES: dict[str, Callable[..., Surface]] = {"cylinder": Cylinder, "sphere": Sphere}
"""Every shape by its ``shape_name``; each takes its :attr:`Surface.parameters` as keywords."""


def surface_from(shape: str, parameters: Mapping[str, float]) -> Surface:
    """The surface of ``shape`` with ``parameters`` (ModelError for an unknown shape or bad
    parameters)."""
    make = SHAPES.get(shape)
    if make is None:
        raise ModelError(f"unknown shape {shape!r} (known: {', '.join(SHAPES)})")
    try:
        return make(**parameters)
    except TypeError as exc:
        raise ModelError(f"bad parameters for a {shape}: {exc}") from exc
