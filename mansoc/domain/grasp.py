"""A contact system on an object: sites in surface coordinates and everything derived from them.

:class:`GraspObject` binds a surface to its contact model and torque scale; :class:`ContactSystem`
is a set of contact sites ``(u, v)`` on it. Frames, wrenches, derivative wrenches, the task error
and epsilon are computed on demand from these, vectorised over the contacts.
"""

from __future__ import annotations

from dataclasses import dataclass, field, is_dataclass, replace
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mansoc.domain.contact import (
    ContactModel,
    PointContactWithFriction,
    contact_wrench_derivatives,
    contact_wrenches,
    wrench_matrix,
)
from mansoc.domain.equilibrium import EquilibriumResult, equilibrium_forces
from mansoc.domain.geometry import as_vector
from mansoc.domain.objects import Surface, SurfaceFrame
from mansoc.domain.quality import ferrari_canny_epsilon
from mansoc.domain.task import Task, TaskEvaluation, evaluate_task
from mansoc.domain.wrench_set import task_scale

__all__ = ["ContactSystem", "GraspObject"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class GraspObject:
    """An object to grasp: surface, contact model, torque scale ρ and centre of mass c."""

    surface: Surface
    contact_model: ContactModel
    torque_scale: float
    center: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if not (np.isfinite(self.torque_scale) and self.torque_scale > 0):
            raise ValueError("torque scale must be a positive finite number")
        object.__setattr__(self, "center", as_vector(self.center))

    @classmethod
    def with_friction(
        cls, surface: Surface, friction: float, torque_scale: float | None = None
    ) -> GraspObject:
        """Point contact with friction; ρ defaults to the shape's characteristic radius."""
        rho = surface.characteristic_radius if torque_scale is None else torque_scale
        return cls(surface, PointContactWithFriction(friction), rho)

    def contacts(self, u: ArrayLike, v: ArrayLike) -> ContactSystem:
        return ContactSystem(self, np.asarray(u, dtype=float), np.asarray(v, dtype=float))


@dataclass(frozen=True, eq=False)
class ContactSystem:
    """Contact sites ``(u_i, v_i)`` on a :class:`GraspObject`."""

    obj: GraspObject
    u: FloatArray
    v: FloatArray

    def __post_init__(self) -> None:
        u = np.atleast_1d(np.asarray(self.u, dtype=float))
        v = np.atleast_1d(np.asarray(self.v, dtype=float))
        if u.shape != v.shape or u.ndim != 1:
            raise ValueError("u and v must be 1-D arrays of equal length")
        u.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "v", v)

    def __len__(self) -> int:
        return int(self.u.shape[0])

    def moved(self, u: ArrayLike, v: ArrayLike) -> ContactSystem:
        return ContactSystem(self.obj, np.asarray(u, dtype=float), np.asarray(v, dtype=float))

    def relocated(self, indices: ArrayLike, points: ArrayLike) -> ContactSystem:
        """The system with contact ``indices[k]`` moved to the surface site closest to
        ``points[k]`` (object frame, m); the others where they are."""
        idx = np.asarray(indices, dtype=np.intp)
        u, v = self.u.copy(), self.v.copy()
        if idx.size:
            u[idx], v[idx] = self.obj.surface.closest(
                np.asarray(points, dtype=float).reshape(-1, 3)
            )
        return self.moved(u, v)

    def subset(self, indices: ArrayLike) -> ContactSystem:
        """The system of the contacts at ``indices`` alone, in that order."""
        idx = np.asarray(indices, dtype=np.intp)
        return ContactSystem(self.obj, self.u[idx], self.v[idx])

    def crossings(self, i: int) -> list[ContactSystem]:
        """The system with contact ``i`` moved just across each sharp feature near it, for
        the Object Prerogative to try where its gradient cannot see across one (a mesh's
        creases, :meth:`mansoc.domain.mesh.MeshContactSystem.crossings`); an analytic
        surface's sites have none."""
        return []

    @property
    def sites(self) -> FloatArray:
        """Where the contacts are, as numbers: equal for the same sites (a memo's key)."""
        return np.concatenate([self.u, self.v])

    @cached_property
    def frame(self) -> SurfaceFrame:
        return self.obj.surface.frame(self.u, self.v)

    @cached_property
    def wrenches(self) -> FloatArray:
        """Per-contact wrench columns ``(k, 6, m)``."""
        return contact_wrenches(
            self.frame, self.obj.contact_model, self.obj.torque_scale, self.obj.center
        )

    @cached_property
    def wrench_derivatives(self) -> tuple[FloatArray, FloatArray]:
        """``∂w/∂u`` and ``∂w/∂v`` per contact, each ``(k, 6, m)``."""
        return contact_wrench_derivatives(
            self.frame, self.obj.contact_model, self.obj.torque_scale, self.obj.center
        )

    @cached_property
    def unit_forces(self) -> FloatArray:
        """The contact model's force columns as unit vectors ``(k, m, 3)``."""
        forces = self.obj.contact_model.forces(self.frame)
        return np.asarray(forces / np.linalg.norm(forces, axis=-1, keepdims=True), dtype=float)

    @property
    def matrix(self) -> FloatArray:
        """The ``6 × m·k`` contact system matrix W."""
        return wrench_matrix(self.wrenches)

    def evaluate(self, task: Task) -> TaskEvaluation:
        return evaluate_task(self.wrenches, task)

    def task_scale(self, task: Task) -> float:
        """The task scale ``k*``: the largest ``k`` with ``k T`` in the wrench set for every
        requirement ``T`` (docs/conventions.md, Task error)."""
        return task_scale(self.wrenches, task.requirements())

    def grip_columns(self, cone_margin: float = 0.0) -> tuple[FloatArray, FloatArray]:
        """The grip LP's wrench columns ``(k, 6, m)`` and force columns ``(k, m, 3)``; with
        ``cone_margin``, those of the pyramid narrowed to ``(1 − margin) μ``, so that every
        force they make stays that fraction of μ inside its cone."""
        model = self.obj.contact_model
        if cone_margin > 0 and model.friction > 0 and is_dataclass(model):
            inner = replace(model, friction=model.friction * (1.0 - cone_margin))
            wrenches = contact_wrenches(self.frame, inner, self.obj.torque_scale, self.obj.center)
            return wrenches, inner.forces(self.frame)
        return self.wrenches, model.forces(self.frame)

    def equilibrium(
        self, external: ArrayLike, min_normal: float = 0.0, cone_margin: float = 0.0
    ) -> EquilibriumResult:
        """Grip forces holding the scaled external wrench (the Equilibrium Prerogative's LP);
        with ``cone_margin``, every force at least that fraction of μ inside its cone."""
        wrenches, forces = self.grip_columns(cone_margin)
        return equilibrium_forces(wrenches, forces, self.frame.n, external, min_normal=min_normal)

    @cached_property
    def epsilon(self) -> float:
        edges = list(self.obj.contact_model.edge_columns)
        return ferrari_canny_epsilon(self.wrenches[:, :, edges])
