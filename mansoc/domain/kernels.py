"""Compiled kernels for the Conditioning agent's hot path (numba), and the switch that picks them.

Each planning iteration scores a dozen hypothetical hand frames, each with every finger's
inverse kinematics, link clearance and weighted capacities. In numpy that is a few hundred calls
on arrays of some fifty rows, and numpy's per-call cost, not the arithmetic, sets the time. The
kernels here do the same computations row by row in compiled loops:

- :func:`reach_rows` — ``WorkspaceModel.solve_arrays`` behind ``Hand.reach_arrays``: a point in
  each finger's base frame, its workspace seed, Newton steps, the weighted index, the joint
  points;
- :func:`compliance_errors` — ``conditioning.compliance_errors`` with ``capacity_arrays``: the
  task error of the contact system as the fingers can apply it, for each frame;
- :func:`error_gradient` — ``conditioning.error_gradient``, the Object Prerogative's analytic
  gradient;
- :func:`task_error` — ``task.evaluate_task``'s error, for the Object Prerogative's line
  search, where the span's basis is well set;
- :func:`surface_task_evaluation` — the same (with the rank and each requirement's residual) for
  sites ``(u, v)`` on a cylinder or a sphere with
  point contacts, from the sites (``Cylinder.frame``/``Sphere.frame`` and
  ``contact.contact_wrenches`` in the same loop, :func:`surface_wrench_systems`, which gives
  the gradient its derivative wrenches too);
- :func:`follow_contacts` — ``displacement.follow_contacts``, the Displacement Prerogative's
  control step of the fingers (the 1 kHz loop's larger half).

The numpy functions stay the definition: every kernel is tested equal to its numpy counterpart
to round-off. The one intended difference: the weighted index is ``W³ √det(J Jᵀ)`` here where
numpy takes the product of the singular values (equal in exact arithmetic; at an exact
singularity the determinant may round to ≤ 0, and the posture then counts as unreachable, where
it would count as reaching with an index of ~1e-20).

numba compiles on first use and caches the machine code on disk beside this package
(``python -m mansoc.domain.kernels`` does it ahead of time; ``make`` runs it at install). Its
import costs ~0.2 s, so the kernels are loaded only by the processes that plan, on their first
call. ``MANSOC_KERNELS=numpy`` (or numba missing) selects the numpy path everywhere; a run
records which path it took.
"""

from __future__ import annotations

import enum
import functools
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, ParamSpec, TypeVar

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "DECLINED",
    "Declined",
    "SiteModel",
    "SlotArrays",
    "backend",
    "clearance_shape",
    "closest_points",
    "compliance_errors",
    "distance_evaluation",
    "distance_gradient",
    "enabled",
    "error_gradient",
    "fast_path",
    "follow_contacts",
    "reach_margins",
    "reach_rows",
    "ready",
    "site_model",
    "surface_distance_error",
    "surface_distance_evaluation",
    "surface_sites",
    "surface_task_evaluation",
    "surface_wrench_systems",
    "task_error",
    "using",
    "warm",
]

if TYPE_CHECKING:
    from mansoc.domain.grasp import GraspObject
    from mansoc.domain.objects import Surface

FloatArray = NDArray[np.float64]
P = ParamSpec("P")
R = TypeVar("R")

_ENV = "MANSOC_KERNELS"
_module: ModuleType | None = None
_choice: bool | None = None  # None: decide from the environment on first use
_ready = False  # the kernels have been loaded (ready())


def enabled() -> bool:
    """Whether the compiled kernels are in use (numba importable, not switched off)."""
    global _choice
    if _choice is None:
        wanted = os.environ.get(_ENV, "compiled").strip().lower() != "numpy"
        _choice = wanted and _load() is not None
    return _choice


def backend() -> str:
    """``"compiled"`` or ``"numpy"``: the path the hot loops take (for logs and summaries)."""
    return "compiled" if enabled() else "numpy"


class Declined(enum.Enum):
    """A fast path's answer where its kernels do not apply (an object they do not know, a span
    whose basis is not well set): the numpy definition answers instead."""

    DECLINED = enum.auto()


DECLINED = Declined.DECLINED


def fast_path(
    compiled: Callable[P, R | Declined],
) -> Callable[[Callable[P, R]], Callable[P, R]]:
    """Give a numpy definition its compiled fast path: the one place that decides which runs.

    The decorated function calls ``compiled`` when the kernels are in use and its definition
    otherwise, or when ``compiled`` returns :data:`DECLINED`. The definition stays reachable as
    ``.definition`` (tests hold the two equal).
    """

    def decorate(definition: Callable[P, R]) -> Callable[P, R]:
        @functools.wraps(definition)
        def chosen(*args: P.args, **kwargs: P.kwargs) -> R:
            if enabled():
                out = compiled(*args, **kwargs)
                if not isinstance(out, Declined):
                    return out
            return definition(*args, **kwargs)

        chosen.definition = definition  # type: ignore[attr-defined]
        return chosen

    return decorate


@contextmanager
def using(compiled: bool) -> Iterator[None]:
    """Force the compiled (if available) or the numpy path inside the block (tests, benchmarks)."""
    global _choice
    before = _choice
    _choice = compiled and _load() is not None
    try:
        yield
    finally:
        _choice = before


_SOURCES = ("_compiled.py", "nearest.py", "arm.py")
"""The files the compiled kernels' source comes from: ``_compiled`` jits functions defined in
the other two, and numba's disk cache watches only the file it caches for."""


def _drop_stale_cache(here: Path | None = None) -> None:
    """Remove ``_compiled``'s numba cache (in ``here/__pycache__``, by default this package's)
    when a source it compiles is newer than it: numba would otherwise keep kernels that inline
    an old ``nearest.closest_point``."""
    here = Path(__file__).resolve().parent if here is None else here
    cached = list((here / "__pycache__").glob("_compiled.*.nb[ic]"))
    if not cached:
        return
    try:
        newest = max((here / name).stat().st_mtime for name in _SOURCES)
        oldest = min(f.stat().st_mtime for f in cached)
    except OSError:
        return
    if newest > oldest:
        for f in cached:
            f.unlink(missing_ok=True)


def _load() -> ModuleType | None:
    global _module
    if _module is None:
        _drop_stale_cache()
        try:
            from mansoc.domain import _compiled
        except ImportError:  # numba missing or broken: the numpy path serves
            return None
        _module = _compiled
    return _module


def _kernels() -> Any:
    module = _load()
    if module is None:
        raise RuntimeError("the compiled kernels are unavailable (numba cannot be imported)")
    return module


@dataclass(frozen=True, eq=False)
class SlotArrays:
    """The mounts and kinematics of ``S`` fingers as the kernels take them: rotations
    ``(S, 3, 3)``, links ``(S, 3)``, abduction offsets, joint ranges and nominal postures
    ``(S, 4)``, reaches ``(S,)``."""

    mount_rotation: FloatArray
    links: FloatArray
    abduction_offset: FloatArray
    joint_min: FloatArray
    joint_max: FloatArray
    joint_nominal: FloatArray
    reach: FloatArray

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            object.__setattr__(self, name, _arg(getattr(self, name)))


def _arg(a: Any, dtype: type[np.generic] = np.float64) -> Any:
    # One array type per argument (C order, ``dtype``, writable), so that the kernels compiled
    # ahead of time are the ones called; a read-only input is copied (they are small).
    if type(a) is np.ndarray and a.dtype == dtype and a.flags.c_contiguous:
        return a if a.flags.writeable else a.copy()  # copy(): a fifth of np.require's cost
    return np.require(a, dtype, ["C", "W"])


def reach_rows(
    rot: FloatArray,
    shift: FloatArray,
    points: FloatArray,
    *,
    origin: FloatArray,
    bin_size: float,
    grid_index: FloatArray,
    grid_joints: FloatArray,
    max_index: float,
    links: FloatArray,
    abduction_offset: float,
    joint_min: FloatArray,
    joint_max: FloatArray,
    joint_nominal: FloatArray,
    steps: int = 8,
    tol: float = 1e-6,
    surface: tuple[int, float, float] = (-1, 0.0, 0.0),
    samples: FloatArray | None = None,
) -> tuple[
    FloatArray, NDArray[np.bool_], FloatArray, FloatArray, FloatArray, FloatArray, FloatArray
]:
    """Points ``(N, 3)`` reached by one kinematic model from base frames ``(N, 3, 3)``,
    ``(N, 3)``: targets in the base frames, reachable, joints, weighted index, residual, the
    joint points ``(N, 5, 3)`` in the points' frame (zero where not reachable) and, for a
    ``surface`` given as (kind: 0 cylinder, 1 sphere; radius; half length, inf if infinite)
    with link ``samples`` ``(S, 5)``, each reaching row's link clearance (inf otherwise)."""
    kind, radius, half_length = surface
    if samples is None:
        kind, samples = -1, _NO_SAMPLES
    out = _kernels().reach_rows(
        _arg(rot),
        _arg(shift),
        _arg(points),
        _arg(origin),
        float(bin_size),
        grid_index,
        grid_joints,
        float(max_index),
        _arg(links),
        float(abduction_offset),
        _arg(joint_min),
        _arg(joint_max),
        _arg(joint_nominal),
        int(steps),
        float(tol),
        int(kind),
        float(radius),
        float(half_length),
        _arg(samples),
    )
    return tuple(out)


_NO_SAMPLES = np.zeros((0, 5))


def compliance_errors(
    frame_rot: FloatArray,
    joints: FloatArray,
    contact: NDArray[np.intp],
    slots: SlotArrays,
    unit_forces: FloatArray,
    wrenches: FloatArray,
    requirements: FloatArray,
    rank_tolerance: float,
    *,
    distance: bool = True,
) -> FloatArray:
    """Compliance task errors ``(F,)`` of ``F`` hand frames ``(F, 3, 3)`` with ``S`` finger
    slots (``slots``: mounts and kinematics; joints ``(F, S, 4)``; slot ``s`` at contact
    ``contact[s]``) on a contact system's wrenches ``(k, 6, m)`` and unit forces
    ``(k, m, 3)``: the distance error, or the paper's without ``distance``."""
    out = _kernels().compliance_errors(
        _arg(frame_rot),
        slots.mount_rotation,
        _arg(joints),
        slots.links,
        slots.abduction_offset,
        slots.joint_min,
        slots.joint_max,
        slots.joint_nominal,
        slots.reach,
        _arg(contact, np.intp),
        _arg(unit_forces),
        _arg(wrenches),
        _arg(requirements),
        float(rank_tolerance),
        bool(distance),
    )
    return np.asarray(out, dtype=float)


def reach_margins(
    rotations: FloatArray,
    origins: FloatArray,
    d: FloatArray,
    a: FloatArray,
    alpha: FloatArray,
    qlim: FloatArray,
) -> FloatArray:
    """``Puma560.reach_margins`` of flange poses (rotations ``(F, 3, 3)``, origins ``(F, 3)``)
    for DH ``d``, ``a``, ``alpha`` and joint limits ``qlim`` ``(6, 2)``."""
    rot, org = _arg(rotations), _arg(origins)
    out = np.empty(rot.shape[0])
    _kernels().reach_margins(rot, org, _arg(d), _arg(a), _arg(alpha), _arg(qlim), out)
    return out


def closest_points(
    w_mat: FloatArray, k: int, m: int, requirements: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``wrench_set.closest_points`` of ``W`` ``(6, k·m)``: squared distances ``(R,)``,
    closest points ``(R, 6)`` and column weights ``(R, k·m)``."""
    d2, points, weights = _kernels().closest_points(_arg(w_mat), int(k), int(m), _arg(requirements))
    return d2, points, weights


def distance_gradient(
    wrenches: FloatArray,
    du: FloatArray,
    dv: FloatArray,
    free: NDArray[np.intp],
    requirements: FloatArray,
    *,
    spread: bool = False,
) -> FloatArray:
    """The distance error's gradient ``(k, 2)`` in the free contacts' ``(u, v)``
    (``wrench_set.distance_gradient`` of ``closest_points``); with ``spread``, the gradient of
    the tie-break ``Σ_T |T − Π_C(T)|``."""
    out = _kernels().distance_gradient(
        _arg(wrenches), _arg(du), _arg(dv), _arg(free, np.intp), _arg(requirements), bool(spread)
    )
    return np.asarray(out, dtype=float)


def distance_evaluation(
    wrenches: FloatArray, requirements: FloatArray, rank_tolerance: float
) -> tuple[float, int, FloatArray]:
    """The distance error of wrenches ``(k, 6, m)``, their rank and each requirement's
    squared distance."""
    error, rank, d2 = _kernels().distance_evaluation(
        _arg(wrenches), _arg(requirements), float(rank_tolerance)
    )
    return float(error), int(rank), d2


def surface_distance_evaluation(
    model: SiteModel, u: FloatArray, v: FloatArray, requirements: FloatArray, rank_tolerance: float
) -> tuple[float, int, FloatArray]:
    """:func:`distance_evaluation` of sites ``(u, v)``, their wrenches built in the kernel."""
    error, rank, d2 = _kernels().surface_distance_evaluation(
        *model.arguments(u, v), _arg(requirements), float(rank_tolerance)
    )
    return float(error), int(rank), d2


def surface_distance_error(
    model: SiteModel, u: FloatArray, v: FloatArray, requirements: FloatArray
) -> tuple[float, float]:
    """The distance error of sites ``(u, v)`` and its tie-break ``Σ_T |T − Π_C(T)|`` (a
    line-search candidate's)."""
    error, spread = _kernels().surface_distance_error(*model.arguments(u, v), _arg(requirements))
    return float(error), float(spread)


def error_gradient(
    wrenches: FloatArray,
    du: FloatArray,
    dv: FloatArray,
    free: NDArray[np.intp],
    requirements: FloatArray,
    rank_tolerance: float,
) -> FloatArray:
    """The task error's gradient ``(k, 2)`` in the free contacts' ``(u, v)`` from wrenches
    ``(k, 6, m)`` and derivative wrenches ``∂w/∂u``, ``∂w/∂v`` (0 for the others)."""
    out = _kernels().error_gradient(
        _arg(wrenches),
        _arg(du),
        _arg(dv),
        _arg(free, np.intp),
        _arg(requirements),
        float(rank_tolerance),
    )
    return np.asarray(out, dtype=float)


def task_error(
    wrenches: FloatArray, requirements: FloatArray, rank_tolerance: float
) -> float | Declined:
    """The task error of wrenches ``(k, 6, m)`` when their span's basis is well set (the kept
    singular values apart: the basis is unique up to signs, which the error ignores);
    :data:`DECLINED` otherwise, where the numpy definition must decide."""
    error = float(
        _kernels().task_error_well_set(_arg(wrenches), _arg(requirements), float(rank_tolerance))
    )
    return DECLINED if error != error else error


@dataclass(frozen=True, eq=False)
class SiteModel:
    """An object as the site kernels know it: a cylinder about z (``kind`` 0) or a sphere (1)
    of ``radius``, point contacts with friction (``columns`` 5) or without (1), the torque
    scale ρ and the centre the torques are taken about."""

    kind: int
    radius: float
    friction: float
    columns: int
    torque_scale: float
    center: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _arg(self.center))

    def arguments(self, u: FloatArray, v: FloatArray) -> tuple[Any, ...]:
        """The site kernels' leading arguments for sites ``(u, v)``."""
        return (
            self.kind,
            self.radius,
            _arg(u),
            _arg(v),
            self.friction,
            self.columns,
            self.torque_scale,
            self.center,
        )


_SHAPES = {"cylinder": 0, "sphere": 1}  # the kernels' codes for the shapes they know
_CONTACTS = {"point_with_friction": 5, "frictionless": 1}  # and their contact models' columns


def clearance_shape(surface: Surface | None) -> tuple[int, float, float]:
    """``surface`` as the reach kernel's link clearance takes it: (shape code, radius, half
    length), the code -1 for none or a shape the kernels do not know."""
    shape = None if surface is None else surface.kernel_shape
    if shape is None or shape.name not in _SHAPES:
        return -1, 0.0, 0.0
    return _SHAPES[shape.name], shape.radius, shape.half_length


@functools.lru_cache(maxsize=32)  # by identity (GraspObject is eq=False); asked many times a step
def site_model(obj: GraspObject) -> SiteModel | None:
    """``obj`` as the site kernels know it, or None (a shape or a contact model they do not
    know): then the site fast paths decline."""
    shape, model = obj.surface.kernel_shape, obj.contact_model
    if shape is None or shape.name not in _SHAPES or model.name not in _CONTACTS:
        return None
    if _CONTACTS[model.name] != model.n_columns:
        return None
    return SiteModel(
        _SHAPES[shape.name],
        shape.radius,
        model.friction,
        model.n_columns,
        obj.torque_scale,
        obj.center,
    )


def surface_wrench_systems(
    model: SiteModel, u: FloatArray, v: FloatArray, *, derivatives: bool = False
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Contact wrenches ``(k, 6, m)`` of sites ``(u, v)`` and, with ``derivatives``, their
    ``∂w/∂u`` and ``∂w/∂v`` (else empty)."""
    w, dwu, dwv = _kernels().surface_wrench_systems(*model.arguments(u, v), derivatives)
    return w, dwu, dwv


def surface_sites(
    model: SiteModel, u: FloatArray, v: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The sites' points and inward normals ``(k, 3)`` and ``|∂p/∂u|``, ``|∂p/∂v|`` ``(k, 2)``."""
    p, n, metric = _kernels().surface_sites(model.kind, model.radius, _arg(u), _arg(v))
    return p, n, metric


def surface_task_evaluation(
    model: SiteModel,
    u: FloatArray,
    v: FloatArray,
    requirements: FloatArray,
    rank_tolerance: float,
) -> tuple[float, int, FloatArray] | Declined:
    """The task error, rank and each requirement's ``|E(T)|²`` of the sites' wrenches, where
    their span's basis is well set (as :func:`task_error`), in one call; else
    :data:`DECLINED`."""
    error, rank, norms = _kernels().surface_task_evaluation(
        *model.arguments(u, v), _arg(requirements), float(rank_tolerance)
    )
    if error != error:
        return DECLINED
    return float(error), int(rank), norms


def follow_contacts(
    thetas: FloatArray,
    targets: FloatArray,
    *,
    links: FloatArray,
    abduction_offset: float,
    joint_min: FloatArray,
    joint_max: FloatArray,
    joint_nominal: FloatArray,
    null_gain: float,
    h: float,
    flat: float,
    steps: int,
    tol: float,
) -> tuple[FloatArray, FloatArray]:
    """One control step of ``N`` fingers of one kinematic model: joints ``(N, 4)`` and
    residuals ``(N,)`` from postures ``(N, 4)`` toward fingertip targets ``(N, 3)``."""
    joints, residual = _kernels().follow_contacts(
        _arg(thetas),
        _arg(targets),
        _arg(links),
        float(abduction_offset),
        _arg(joint_min),
        _arg(joint_max),
        _arg(joint_nominal),
        float(null_gain),
        float(h),
        float(flat),
        int(steps),
        float(tol),
    )
    return joints, residual


def ready() -> None:
    """Load the kernels now (import, disk cache, first dispatch) if they are in use, so that
    the first planning step does not pay for it (~0.4 s); once per process."""
    global _ready
    if not _ready and enabled():
        warm()
    _ready = True


def warm() -> float:
    """Compile (or load from the disk cache) every kernel; the seconds it took."""
    t0 = time.perf_counter()
    k = _kernels()
    eye = np.eye(3)[None]
    grid = np.ones((3, 3, 3))
    posture = np.array([0.0, 0.6, 0.9, 0.8])
    limits = (np.full(4, -2.0), np.full(4, 2.0), np.zeros(4))
    k.reach_rows(
        eye, np.zeros((1, 3)), np.full((1, 3), 0.05), np.zeros(3), 0.01, grid,
        np.broadcast_to(posture, (3, 3, 3, 4)).copy(), 1.0, np.full(3, 0.04), 0.01,
        *limits, 8, 1e-6, 0, 0.05, np.inf, np.ones((2, 5)) / 5,
    )  # fmt: skip
    k.compliance_errors(
        eye, eye, posture[None, None], np.full((1, 3), 0.04), np.full(1, 0.01),
        limits[0][None], limits[1][None], limits[2][None], np.ones(1), np.zeros(1, np.intp),
        np.tile(np.eye(3)[None, :2], (1, 1, 1)), np.ones((1, 6, 2)), np.eye(6), 1e-9, True,
    )  # fmt: skip
    w = np.ones((1, 6, 2))
    k.error_gradient(w, w, w, np.zeros(1, np.intp), np.eye(6), 1e-9)
    k.task_error_well_set(np.ones((1, 6, 2)), np.eye(6), 1e-9)
    k.distance_gradient(w, w, w, np.zeros(1, np.intp), np.eye(6), True)
    k.closest_points(np.ones((6, 2)), 1, 2, np.eye(6))
    dh = np.ones(6)
    k.reach_margins(eye, np.ones((1, 3)), dh, dh, dh, np.ones((6, 2)), np.zeros(1))
    k.distance_evaluation(w, np.eye(6), 1e-9)
    site = np.zeros(1)
    k.surface_distance_evaluation(0, 0.05, site, site, 0.5, 5, 0.05, np.zeros(3), np.eye(6), 1e-9)
    k.surface_distance_error(0, 0.05, site, site, 0.5, 5, 0.05, np.zeros(3), np.eye(6))
    k.surface_task_evaluation(0, 0.05, site, site, 0.5, 5, 0.05, np.zeros(3), np.eye(6), 1e-9)
    k.surface_wrench_systems(1, 0.05, site, site, 0.5, 5, 0.05, np.zeros(3), True)
    k.surface_sites(0, 0.05, site, site)
    k.follow_contacts(
        posture[None].copy(), np.full((1, 3), 0.05), np.full(3, 0.04), 0.01, *limits,
        0.01, 1e-6, 1e-12, 12, 1e-8,
    )  # fmt: skip
    return time.perf_counter() - t0


if __name__ == "__main__":
    if _load() is None:
        print("numba is unavailable: the numpy path will be used")
    else:
        print(f"compiled kernels ready in {warm():.1f} s")
