"""The compiled kernels' entry points: loading them, and each kernel's arguments marshalled.

:mod:`mansoc.domain._compiled` holds the kernels (numba); this module loads it (dropping a stale
disk cache first), passes each kernel one array type per argument (C order, float64, writable,
so the kernels compiled ahead of time are the ones called), and gives the argument structures
the kernels take (:mod:`mansoc.domain.kernel_args`). Which path runs is not decided here:
:mod:`mansoc.domain.kernels` decides, and the domain's fast paths call these.
"""

from __future__ import annotations

import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mansoc.domain.kernel_args import FingerArrays, ReachArrays, SiteModel, SlotArrays, arg
from mansoc.domain.kernels import DECLINED, Declined

__all__ = [
    "closest_points",
    "compliance_errors",
    "distance_evaluation",
    "distance_gradient",
    "distance_jacobian",
    "error_gradient",
    "follow_contacts",
    "gauss_newton_solve",
    "hand_step",
    "joint_torques",
    "load",
    "mesh_frames",
    "reach_margins",
    "reach_rows",
    "surface_distance_error",
    "surface_distance_evaluation",
    "surface_distance_jacobian",
    "surface_gauss_newton",
    "surface_sites",
    "surface_task_evaluation",
    "surface_wrench_systems",
    "task_error",
    "walk_faces",
    "walk_from",
    "warm",
    "wrenches_of_forces",
]

FloatArray = NDArray[np.float64]

_module: ModuleType | None = None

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


def load() -> ModuleType | None:
    """The compiled kernels' module, or None where numba cannot be imported."""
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
    module = load()
    if module is None:
        raise RuntimeError("the compiled kernels are unavailable (numba cannot be imported)")
    return module


def reach_rows(
    rot: FloatArray,
    shift: FloatArray,
    points: FloatArray,
    model: ReachArrays,
    *,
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
        arg(rot),
        arg(shift),
        arg(points),
        *model.arguments(),
        int(steps),
        float(tol),
        int(kind),
        float(radius),
        float(half_length),
        arg(samples),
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
        arg(frame_rot),
        slots.mount_rotation,
        arg(joints),
        slots.links,
        slots.abduction_offset,
        slots.joint_min,
        slots.joint_max,
        slots.joint_nominal,
        slots.reach,
        arg(contact, np.intp),
        arg(unit_forces),
        arg(wrenches),
        arg(requirements),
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
    rot, org = arg(rotations), arg(origins)
    out = np.empty(rot.shape[0])
    _kernels().reach_margins(rot, org, arg(d), arg(a), arg(alpha), arg(qlim), out)
    return out


def closest_points(
    w_mat: FloatArray, k: int, m: int, requirements: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``wrench_set.closest_points`` of ``W`` ``(6, k·m)``: squared distances ``(R,)``,
    closest points ``(R, 6)`` and column weights ``(R, k·m)``."""
    d2, points, weights = _kernels().closest_points(arg(w_mat), int(k), int(m), arg(requirements))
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
    the tie-break ``Σ_T max(|T − Π_C(T)| − MET, 0)``."""
    out = _kernels().distance_gradient(
        arg(wrenches), arg(du), arg(dv), arg(free, np.intp), arg(requirements), bool(spread)
    )
    return np.asarray(out, dtype=float)


def distance_jacobian(
    wrenches: FloatArray,
    du: FloatArray,
    dv: FloatArray,
    free: NDArray[np.intp],
    requirements: FloatArray,
    face_tolerance: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The residuals' face-held derivatives ``(R, 6, k, 2)``, the residuals ``(R, 6)``, the
    squared distances ``(R,)`` (``wrench_set.distance_jacobian`` of ``closest_points``) and
    the error's gradient ``(k, 2)``."""
    jac, res, d2, grad = _kernels().distance_jacobian(
        arg(wrenches), arg(du), arg(dv), arg(free, np.intp), arg(requirements),
        float(face_tolerance),
    )  # fmt: skip
    return np.asarray(jac), np.asarray(res), np.asarray(d2), np.asarray(grad)


def surface_distance_jacobian(
    model: SiteModel,
    u: FloatArray,
    v: FloatArray,
    free: NDArray[np.intp],
    requirements: FloatArray,
    face_tolerance: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """:func:`distance_jacobian` of the sites' wrench systems."""
    jac, res, d2, grad = _kernels().surface_distance_jacobian(
        *model.arguments(u, v), arg(free, np.intp), arg(requirements), float(face_tolerance)
    )
    return np.asarray(jac), np.asarray(res), np.asarray(d2), np.asarray(grad)


def gauss_newton_solve(
    jac: FloatArray, res: FloatArray, d2: FloatArray, metric: FloatArray, cutoff: float
) -> FloatArray:
    """The Gauss–Newton step per metre ``(k, 2)``."""
    step = _kernels().gauss_newton_solve(arg(jac), arg(res), arg(d2), arg(metric), float(cutoff))
    return np.asarray(step)


def surface_gauss_newton(
    model: SiteModel,
    u: FloatArray,
    v: FloatArray,
    free: NDArray[np.intp],
    requirements: FloatArray,
    face_tolerance: float,
    metric: FloatArray,
    cutoff: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The sites' Gauss–Newton step (per metre), gradient (per site coordinate), both
    ``(k, 2)``, and squared distances."""
    step, grad, d2 = _kernels().surface_gauss_newton(
        *model.arguments(u, v), arg(free, np.intp), arg(requirements), float(face_tolerance),
        arg(metric), float(cutoff),
    )  # fmt: skip
    return np.asarray(step), np.asarray(grad), np.asarray(d2)


def distance_evaluation(
    wrenches: FloatArray, requirements: FloatArray, rank_tolerance: float
) -> tuple[float, int, FloatArray]:
    """The distance error of wrenches ``(k, 6, m)``, their rank and each requirement's
    squared distance."""
    error, rank, d2 = _kernels().distance_evaluation(
        arg(wrenches), arg(requirements), float(rank_tolerance)
    )
    return float(error), int(rank), d2


def surface_distance_evaluation(
    model: SiteModel, u: FloatArray, v: FloatArray, requirements: FloatArray, rank_tolerance: float
) -> tuple[float, int, FloatArray]:
    """:func:`distance_evaluation` of sites ``(u, v)``, their wrenches built in the kernel."""
    error, rank, d2 = _kernels().surface_distance_evaluation(
        *model.arguments(u, v), arg(requirements), float(rank_tolerance)
    )
    return float(error), int(rank), d2


def surface_distance_error(
    model: SiteModel, u: FloatArray, v: FloatArray, requirements: FloatArray
) -> tuple[float, float]:
    """The distance error of sites ``(u, v)`` and its tie-break
    ``Σ_T max(|T − Π_C(T)| − MET, 0)`` (a line-search candidate's)."""
    error, spread = _kernels().surface_distance_error(*model.arguments(u, v), arg(requirements))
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
        arg(wrenches),
        arg(du),
        arg(dv),
        arg(free, np.intp),
        arg(requirements),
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
        _kernels().task_error_well_set(arg(wrenches), arg(requirements), float(rank_tolerance))
    )
    return DECLINED if error != error else error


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
    p, n, metric = _kernels().surface_sites(model.kind, model.radius, arg(u), arg(v))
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
        *model.arguments(u, v), arg(requirements), float(rank_tolerance)
    )
    if error != error:
        return DECLINED
    return float(error), int(rank), norms


def follow_contacts(
    thetas: FloatArray,
    targets: FloatArray,
    finger: FingerArrays,
    *,
    null_gain: float,
    h: float,
    flat: float,
    steps: int,
    tol: float,
) -> tuple[FloatArray, FloatArray]:
    """One control step of ``N`` fingers of one kinematic model: joints ``(N, 4)`` and
    residuals ``(N,)`` from postures ``(N, 4)`` toward fingertip targets ``(N, 3)``."""
    joints, residual = _kernels().follow_contacts(
        arg(thetas),
        arg(targets),
        *finger.arguments(),
        float(null_gain),
        float(h),
        float(flat),
        int(steps),
        float(tol),
    )
    return joints, residual


def hand_step(
    frame_rot: FloatArray,
    frame_shift: FloatArray,
    slots: SlotArrays,
    tips: FloatArray,
    thetas: FloatArray,
    *,
    null_gain: float,
    h: float,
    flat: float,
    steps: int,
    tol: float,
    limit_tol: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """One control step of ``S`` fingers (``slots``) of a hand at frame ``(R, t)`` toward
    object-frame fingertips ``(S, 3)`` from postures ``(S, 4)``: joints ``(S, 4)``, residuals,
    within (1/0), weights, indices ``(S,)`` and joint points ``(S, 5, 3)``."""
    out = _kernels().hand_step(
        arg(frame_rot),
        arg(frame_shift),
        slots.mount_rotation,
        slots.mount_translation,
        arg(tips),
        arg(thetas),
        slots.links,
        slots.abduction_offset,
        slots.joint_min,
        slots.joint_max,
        slots.joint_nominal,
        float(null_gain),
        float(h),
        float(flat),
        int(steps),
        float(tol),
        float(limit_tol),
    )
    return out  # type: ignore[no-any-return]


def joint_torques(
    frame_rot: FloatArray, slots: SlotArrays, thetas: FloatArray, forces: FloatArray
) -> FloatArray:
    """``τ = Jᵀ f`` ``(S, 4)`` of ``S`` fingers (``slots``) of a hand whose frame has rotation
    ``frame_rot``, at postures ``(S, 4)``, for fingertip forces ``(S, 3)`` (object frame)."""
    out = _kernels().joint_torques(
        arg(frame_rot), slots.mount_rotation, arg(thetas), arg(forces), slots.links,
        slots.abduction_offset,
    )  # fmt: skip
    return np.asarray(out, dtype=float)


def mesh_frames(
    vertices: FloatArray,
    faces: NDArray[np.intp],
    corner_normals: FloatArray,
    face_of: NDArray[np.intp],
    bary: FloatArray,
    polar: float,
    alpha: float,
) -> FloatArray | None:
    """``mesh.frames_at`` (no fillets): the ``SurfaceFrame`` fields ``(12, k, 3)``; None where
    a face's corner normals cancel."""
    out = np.empty((12, len(face_of), 3))
    ok = _kernels().mesh_frames(
        arg(vertices), arg(faces, np.int64), arg(corner_normals), arg(face_of, np.int64),
        arg(bary), float(polar), float(alpha), out,
    )  # fmt: skip
    return out if ok else None


def _walk_tables(tables: Any, neighbours: NDArray[np.intp]) -> tuple[Any, ...]:
    """A mesh's walk tables (``mesh._WalkTables``) and neighbours as the kernels take them."""
    return (
        arg(tables.e1), arg(tables.e2), arg(tables.gram_inv), arg(tables.edge_unit),
        arg(tables.edge_out), arg(tables.slots, np.int64), arg(tables.crease, np.bool_),
        arg(neighbours, np.int64),
    )  # fmt: skip


def walk_faces(
    tables: Any,
    neighbours: NDArray[np.intp],
    face: int,
    d: tuple[float, float, float],
    b: tuple[float, float, float],
    remaining: float,
    beyond: float,
) -> tuple[int, tuple[float, float, float], bool, bool]:
    """``mesh.walk_faces`` on the walk tables (``mesh._WalkTables``)."""
    d_arr, b_arr = np.array(d, dtype=float), np.array(b, dtype=float)
    end, ended, crossed = _kernels().walk_faces(
        _walk_tables(tables, neighbours), int(face), d_arr, b_arr, float(remaining), float(beyond)
    )
    return int(end), (float(b_arr[0]), float(b_arr[1]), float(b_arr[2])), bool(ended), bool(crossed)


def walk_from(
    surface: Any,
    face: int,
    b: tuple[float, float, float],
    du: float,
    dv: float,
    beyond: float,
    polar: float,
) -> tuple[bool, int, tuple[float, float, float], bool, bool]:
    """``mesh.walk_from`` on a fillet-free ``mesh.MeshSurface``."""
    b_arr = np.array(b, dtype=float)
    moved, end, ended, crossed = _kernels().walk_from(
        arg(surface.vertices), arg(surface.faces, np.int64), arg(surface.corner_normals),
        _walk_tables(surface.walk_tables, surface.neighbours), int(face), b_arr, float(du),
        float(dv), float(beyond), float(polar),
    )  # fmt: skip
    if not moved:
        return False, int(face), b, True, False
    out = (float(b_arr[0]), float(b_arr[1]), float(b_arr[2]))
    return True, int(end), out, bool(ended), bool(crossed)


def wrenches_of_forces(
    forces: FloatArray, points: FloatArray, torque_scale: float, center: FloatArray
) -> FloatArray:
    """``contact.wrenches_of_forces`` of ``(k, m, 3)`` forces: ``(k, 6, m)``."""
    out = _kernels().wrenches_of_forces(arg(forces), arg(points), float(torque_scale), arg(center))
    return np.asarray(out)


def warm() -> float:
    """Compile (or load from the disk cache) every kernel; the seconds it took."""
    t0 = time.perf_counter()
    _kernels().warm()
    return time.perf_counter() - t0
