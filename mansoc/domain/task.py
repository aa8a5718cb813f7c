"""The task, its requirement set and the task error (the Object Prerogative).

Conventions: docs/conventions.md, Task error.

A task gives robustness thresholds ``Ω_R`` (one per object axis) and an anticipated load ``Ω_T``
(a wrench the contacts must be able to apply). Its requirement set is ``±Ω_Ri e_i`` for every
``Ω_Ri > 0`` plus ``Ω_T`` when non-zero.

Two task errors, chosen by :attr:`Task.error`:

- ``"distance"`` (the default): ``Σ_T |T − Π_C(T)|²``, each requirement's squared distance to
  the wrench set ``C`` the contacts can apply (:mod:`mansoc.domain.wrench_set`). Zero exactly
  when every requirement lies in ``C``; it depends on no basis.
- ``"paper"``: the paper's literal formula. ``E = T − Σ mag_i b_i`` removes the part of each
  requirement ``T`` that lies in the contact wrench space within the contact system's
  capability, with ``b_i`` the left singular vectors of ``W`` above the rank tolerance and the
  one-sided capability ``cap(d) = Σ_contacts max(0, max_k d · w_k)``; for
  ``s_i = sign(T · b_i)``::

      E(T) = T − Σ_i s_i · min(cap(s_i b_i), |T · b_i|) · b_i

  and the error is ``Σ_T |E(T)|²``. Kept to compare with the paper: where ``W`` has repeated
  singular values it depends on the basis LAPACK returns, and it scores 0 for some grasps that
  cannot apply a required wrench (docs/conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mansoc.domain.contact import RANK_TOLERANCE, wrench_basis, wrench_matrix
from mansoc.domain.geometry import as_vector
from mansoc.domain.wrench_set import closest_points

__all__ = [
    "AXIS_NAMES",
    "ERRORS",
    "ErrorKind",
    "Task",
    "TaskEvaluation",
    "capability",
    "column_max",
    "evaluate_task",
    "task_error",
    "task_errors",
]

FloatArray = NDArray[np.float64]

AXIS_NAMES = ("fx", "fy", "fz", "tx", "ty", "tz")

ErrorKind = Literal["distance", "paper"]
ERRORS: tuple[ErrorKind, ...] = ("distance", "paper")


@dataclass(frozen=True, eq=False)
class Task:
    """Robustness thresholds ``Ω_R`` (6, non-negative), an anticipated load ``Ω_T`` (6) and
    which task error scores a contact system (``"distance"`` or ``"paper"``)."""

    robustness: FloatArray
    load: FloatArray
    error: ErrorKind = "distance"
    _requirements: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        robustness = as_vector(self.robustness, 6)
        load = as_vector(self.load, 6)
        if not (np.all(np.isfinite(robustness)) and np.all(np.isfinite(load))):
            raise ValueError("task thresholds and load must be finite")
        if np.any(robustness < 0):
            raise ValueError("robustness thresholds must be non-negative")
        if self.error not in ERRORS:
            raise ValueError(f"task error must be one of {', '.join(ERRORS)}, not {self.error!r}")
        object.__setattr__(self, "robustness", robustness)
        object.__setattr__(self, "load", load)
        object.__setattr__(self, "_requirements", self._requirement_rows())

    @classmethod
    def uniform(
        cls,
        threshold: float = 1.0,
        load: ArrayLike = (0, 0, 0, 0, 0, 0),
        error: ErrorKind = "distance",
    ) -> Task:
        return cls(np.full(6, float(threshold)), np.asarray(load, dtype=float), error)

    @property
    def distance(self) -> bool:
        """Whether the task error is the distance error (the default)."""
        return self.error == "distance"

    def requirements(self) -> FloatArray:
        """The requirement set as rows ``(m, 6)``: ``+Ω_Ri e_i, −Ω_Ri e_i`` …, then ``Ω_T``
        (built once: read-only)."""
        return self._requirements

    def _requirement_rows(self) -> FloatArray:
        rows: list[FloatArray] = []
        for i, omega in enumerate(self.robustness):
            if omega > 0:
                e = np.zeros(6)
                e[i] = omega
                rows.extend([e, -e])
        if np.any(self.load != 0):
            rows.append(np.array(self.load, dtype=float))
        out = np.array(rows, dtype=float).reshape(-1, 6)
        out.setflags(write=False)
        return out

    def requirement_labels(self) -> list[str]:
        labels: list[str] = []
        for name, omega in zip(AXIS_NAMES, self.robustness, strict=True):
            if omega > 0:
                labels.extend([f"+{name}", f"-{name}"])
        if np.any(self.load != 0):
            labels.append("load")
        return labels


@dataclass(frozen=True, eq=False)
class TaskEvaluation:
    """The task error of one contact system, with its parts: the rank and basis of its wrench
    span, each requirement's residual ``E(T)`` (the distance error's ``T − Π_C(T)``) and, for
    the distance error, each requirement's closest point of the wrench set."""

    error: float
    rank: int
    basis: FloatArray
    requirements: FloatArray
    residuals: FloatArray
    closest: FloatArray | None = None

    @property
    def residual_norms2(self) -> FloatArray:
        return np.asarray(np.sum(self.residuals**2, axis=1), dtype=float)


def column_max(x: FloatArray) -> FloatArray:
    """``x.max(axis=-1)`` for a short last axis (a contact's few pyramid columns), as pairwise
    maxima: numpy's reduction over a tiny inner axis costs twenty times more."""
    out = x[..., 0]
    for j in range(1, x.shape[-1]):
        out = np.maximum(out, x[..., j])
    return np.asarray(out, dtype=float)


def capability(directions: ArrayLike, wrenches: ArrayLike) -> FloatArray:
    """One-sided capability ``cap(d) = Σ_contacts max(0, max_k d · w_k)``.

    ``directions`` is ``(..., 6)`` (unit), ``wrenches`` ``(k, 6, m)``; returns shape ``(...)``.
    """
    d = np.asarray(directions, dtype=float)
    w = np.asarray(wrenches, dtype=float)
    if w.size == 0:
        return np.zeros(d.shape[:-1])
    # (..., k, m): the projection of every contact column on every direction (one matmul:
    # einsum does not reach BLAS here and was most of the task error's cost).
    k, _, m = w.shape
    proj = (d @ np.moveaxis(w, 1, 0).reshape(6, k * m)).reshape(*d.shape[:-1], k, m)
    return np.asarray(np.sum(np.maximum(column_max(proj), 0.0), axis=-1), dtype=float)


def evaluate_task(wrenches: ArrayLike, task: Task) -> TaskEvaluation:
    """The task error of contact wrenches ``(k, 6, m)``, with rank, basis and residuals."""
    w = np.asarray(wrenches, dtype=float)
    reqs = task.requirements()
    if w.size == 0:
        # No contact: the wrench set is the origin, each requirement its own residual.
        closest = np.zeros_like(reqs) if task.distance else None
        return TaskEvaluation(
            float(np.sum(reqs**2)), 0, np.zeros((6, 0)), reqs, reqs.copy(), closest
        )
    basis = wrench_basis(wrench_matrix(w))
    if task.distance:
        near = closest_points(w, reqs)
        return TaskEvaluation(near.error, basis.shape[1], basis, reqs, near.residuals, near.points)
    proj = reqs @ basis  # (m, r)
    signs = np.sign(proj)
    directions = signs[..., None] * basis.T[None, :, :]  # (m, r, 6)
    caps = capability(directions, w)  # (m, r)
    mags = np.minimum(caps, np.abs(proj))
    residuals = reqs - np.einsum("mr,mr,ir->mi", signs, mags, basis)
    error = float(np.sum(residuals**2))
    return TaskEvaluation(error, basis.shape[1], basis, reqs, residuals)


def task_errors(wrenches: ArrayLike, task: Task) -> FloatArray:
    """:func:`evaluate_task`'s error for a batch of contact systems ``(B, k, 6, m)`` at once.

    For the paper's error each system keeps its own basis (its left singular vectors above the
    rank tolerance); the vectors below it are zeroed, which drops them from the decomposition
    exactly.
    """
    w = np.asarray(wrenches, dtype=float)
    reqs = task.requirements()
    b = w.shape[0]
    if w.size == 0:  # no contact: each requirement its own residual, for either error
        return np.full(b, float(np.sum(reqs**2)))
    if task.distance:
        return np.array([closest_points(system, reqs).error for system in w])
    mat = np.moveaxis(w, 2, 1).reshape(b, 6, -1)  # (B, 6, k·m): each system's W
    u, sv, _ = np.linalg.svd(mat, full_matrices=False)  # u: (B, 6, r)
    keep = sv > RANK_TOLERANCE * sv[:, :1]  # none of an all-zero system (sv > 0 fails)
    basis = u * keep[:, None, :]
    proj = np.einsum("mi,bir->bmr", reqs, basis)
    signs = np.sign(proj)
    directions = signs[..., None] * np.swapaxes(basis, 1, 2)[:, None, :, :]  # (B, R, r, 6)
    n_req, rank = directions.shape[1:3]
    k, m = w.shape[1], w.shape[3]
    colproj = (directions.reshape(b, n_req * rank, 6) @ mat).reshape(b, n_req, rank, k, m)
    caps = np.sum(np.maximum(column_max(colproj), 0.0), axis=-1)  # (B, R, r)
    mags = np.minimum(caps, np.abs(proj))
    residuals = reqs[None] - np.einsum("bmr,bmr,bir->bmi", signs, mags, basis)
    return np.asarray(np.sum(residuals**2, axis=(1, 2)), dtype=float)


def task_error(wrenches: ArrayLike, task: Task) -> float:
    """The scalar task error ``Σ_T |E(T)|²``."""
    return evaluate_task(wrenches, task).error
