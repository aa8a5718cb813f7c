"""The finger workspace model: offline inverse kinematics (docs/conventions.md, Workspace model).

For every bin of a regular 3-D grid over the finger's workspace (default bin 6.35 mm, the paper's
0.25 in) the model stores the joint solution that maximises the weighted manipulability index
among those placing the fingertip at the bin centre, and that index (0 where unreachable).

The search is exact in structure and sampled in one dimension. The abduction angle is fixed by
the target's azimuth (two branches: the finger plane facing the target or facing away), which
leaves a planar 3R chain with a 1-D self-motion. That self-motion is parameterised by the
absolute angle ``φ3`` of the distal link: for each ``φ3`` the proximal two links solve a 2R
problem in closed form (elbow up and down). All bins × branches × ``φ3`` samples are evaluated
at once with numpy (in chunks), and the best sample per bin is refined by a parabolic fit in
``φ3``. The index uses ``Π σ_i = |r| · sqrt(det P)``, ``P`` the planar 2×3 block of ``J Jᵀ``.

Lookups interpolate the index (and its gradient field) trilinearly; a joint solution for an
arbitrary point starts from the best neighbouring bin and is refined by Newton steps, and the
index reported for it is the exact weighted index at the refined joints.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import RegularGridInterpolator

from mansoc.domain import kernel_args
from mansoc.domain.finger import FingerModel
from mansoc.domain.geometry import as_vector

__all__ = [
    "ALGORITHM_VERSION",
    "DEFAULT_BIN",
    "FingerSolution",
    "WorkspaceModel",
    "build_workspace",
    "workspace_key",
]

FloatArray = NDArray[np.float64]
ProgressCallback = Callable[[int, int], None]

DEFAULT_BIN = 0.00635
"""The paper's 0.25 in bin, in metres."""
ALGORITHM_VERSION = 1
DEFAULT_SAMPLES = 180
_CHUNK = 1024


@dataclass(frozen=True, eq=False)
class FingerSolution:
    """A finger's answer for one fingertip target (in its base frame)."""

    reachable: bool
    joints: FloatArray
    index: float
    residual: float


def workspace_key(finger: FingerModel, bin_size: float, samples: int) -> str:
    """Hash of everything the model depends on: the cache key."""
    payload = {
        "finger": finger.fingerprint(),
        "bin": round(float(bin_size), 12),
        "samples": int(samples),
        "version": ALGORITHM_VERSION,
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def _wrap(a: FloatArray) -> FloatArray:
    return np.asarray((a + np.pi) % (2 * np.pi) - np.pi, dtype=float)


def _planar_candidates(
    finger: FingerModel, r: FloatArray, z: FloatArray, phi3: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Flexion joints ``(P, K, E, 3)`` and weighted index ``(P, K, E)`` for planar targets.

    ``r`` is the signed distance of the target from the abduction axis in the finger plane,
    ``z`` its height; ``phi3`` is ``(P, K)``: candidate absolute angles of the distal link.
    E: elbow branches. The abduction weight enters through ``theta0`` in the caller.
    """
    l1, l2, l3 = (float(x) for x in finger.links)
    rho = (r - finger.abduction_offset)[:, None]
    wx = rho - l3 * np.cos(phi3)
    wy = z[:, None] - l3 * np.sin(phi3)
    cos_q2 = (wx**2 + wy**2 - l1**2 - l2**2) / (2 * l1 * l2)
    feasible = np.abs(cos_q2) <= 1.0
    q2 = np.arccos(np.clip(cos_q2, -1.0, 1.0))[..., None] * np.array([1.0, -1.0])
    q1 = _wrap(np.arctan2(wy, wx)[..., None] - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2)))
    q3 = _wrap(phi3[..., None] - q1 - q2)
    # Π σ_i = |r| · sqrt(det P), det P by Cauchy–Binet over the planar Jacobian's columns.
    p2 = q1 + q2
    s1, s2, s3 = l1 * np.sin(q1), l2 * np.sin(p2), l3 * np.sin(phi3)[..., None]
    c1, c2, c3 = l1 * np.cos(q1), l2 * np.cos(p2), l3 * np.cos(phi3)[..., None]
    dr = (-(s1 + s2 + s3), -(s2 + s3), -s3)
    dh = (c1 + c2 + c3, c2 + c3, c3)
    m01 = dr[0] * dh[1] - dr[1] * dh[0]
    m02 = dr[0] * dh[2] - dr[2] * dh[0]
    m12 = dr[1] * dh[2] - dr[2] * dh[1]
    manip = np.abs(r)[:, None, None] * np.sqrt(m01**2 + m02**2 + m12**2)
    flex = np.stack([q1, q2, q3], axis=-1)
    lo, hi = finger.joint_min[1:], finger.joint_max[1:]
    ok = feasible[..., None] & np.all((flex >= lo) & (flex <= hi), axis=-1)
    return flex, np.where(ok, manip, 0.0)


def _weighted(
    finger: FingerModel, theta0: FloatArray, flex: FloatArray, manip: FloatArray
) -> tuple[FloatArray, FloatArray]:
    joints = np.concatenate(
        [
            np.broadcast_to(theta0.reshape(-1, *([1] * (flex.ndim - 2)), 1), (*flex.shape[:-1], 1)),
            flex,
        ],
        axis=-1,
    )
    return joints, finger.joint_limit_weight(joints) ** 3 * manip


def _best_on_branch(
    finger: FingerModel, r: FloatArray, z: FloatArray, theta0: FloatArray, samples: int
) -> tuple[FloatArray, FloatArray]:
    """Best joints ``(P, 4)`` and index ``(P,)`` over the self-motion, for planar targets."""
    step = 2 * np.pi / samples
    grid = -np.pi + step * np.arange(samples)
    phi3 = np.broadcast_to(grid, (r.size, samples))
    flex, manip = _planar_candidates(finger, r, z, phi3)
    joints, index = _weighted(finger, theta0, flex, manip)
    flat = index.reshape(r.size, -1)
    best = flat.argmax(axis=1)
    k, e = np.unravel_index(best, index.shape[1:])
    rows = np.arange(r.size)
    best_index = flat[rows, best]
    best_joints = joints[rows, k, e]

    # Golden-section search in φ3 over the two sample steps around the best sample: the optimum
    # may sit at the edge of the feasible interval (a joint limit), between samples.
    lo = grid[k] - step
    hi = grid[k] + step
    g = (math.sqrt(5) - 1) / 2

    def at(phi: FloatArray) -> tuple[FloatArray, FloatArray]:
        fl, mp = _planar_candidates(finger, r, z, phi[:, None])
        jj, ix = _weighted(finger, theta0, fl, mp)
        return jj[rows, 0, e], ix[rows, 0, e]

    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    (ja, fa), (jb, fb) = at(a), at(b)
    for _ in range(16):
        left = fa >= fb  # the maximum lies in [lo, b]
        hi = np.where(left, b, hi)
        lo = np.where(left, lo, a)
        new = np.where(left, hi - g * (hi - lo), lo + g * (hi - lo))
        jn, fn = at(new)
        # left: (a, b) <- (new, a); right: (a, b) <- (b, new).
        a, b = np.where(left, new, b), np.where(left, a, new)
        fa, fb = np.where(left, fn, fb), np.where(left, fa, fn)
        ja, jb = np.where(left[:, None], jn, jb), np.where(left[:, None], ja, jn)
    for jj, ff in ((ja, fa), (jb, fb)):
        better = ff > best_index
        best_index = np.where(better, ff, best_index)
        best_joints = np.where(better[:, None], jj, best_joints)
    return best_joints, best_index


def _best_solutions(
    finger: FingerModel, targets: FloatArray, samples: int
) -> tuple[FloatArray, FloatArray]:
    """Best joints ``(n, 4)`` and index ``(n,)`` per target over both abduction branches."""
    n = targets.shape[0]
    best_index = np.zeros(n)
    best_joints = np.full((n, 4), np.nan)
    x, y, z = targets[:, 0], targets[:, 1], targets[:, 2]
    for side in (1.0, -1.0):
        theta0 = np.arctan2(side * y, side * x)
        ok = (theta0 >= finger.joint_min[0]) & (theta0 <= finger.joint_max[0])
        sel = np.flatnonzero(ok)
        if sel.size == 0:
            continue
        r = side * np.hypot(x[sel], y[sel])
        joints, index = _best_on_branch(finger, r, z[sel], theta0[sel], samples)
        better = index > best_index[sel]
        best_index[sel[better]] = index[better]
        best_joints[sel[better]] = joints[better]
    return best_joints, best_index


@dataclass(frozen=True, eq=False)
class WorkspaceModel:
    """Best joint solution and weighted index per bin of a grid in the finger's base frame."""

    key: str
    origin: FloatArray
    bin_size: float
    index: FloatArray
    joints: FloatArray
    _interp: RegularGridInterpolator = field(init=False, repr=False)
    _kernel_arguments: dict[FingerModel, kernel_args.ReachArrays] = field(
        init=False, repr=False, default_factory=dict
    )

    def __post_init__(self) -> None:
        origin = as_vector(self.origin)
        object.__setattr__(self, "origin", origin)
        shape = self.index.shape
        axes = tuple(origin[i] + self.bin_size * np.arange(shape[i]) for i in range(3))
        gradient = np.stack(list(np.gradient(self.index, self.bin_size)), axis=-1)
        fields = np.concatenate([self.index[..., None], gradient], axis=-1)
        interp = RegularGridInterpolator(axes, fields, bounds_error=False, fill_value=0.0)
        object.__setattr__(self, "_interp", interp)

    @property
    def shape(self) -> tuple[int, int, int]:
        s = self.index.shape
        return (int(s[0]), int(s[1]), int(s[2]))

    @property
    def reachable_fraction(self) -> float:
        return float(np.mean(self.index > 0))

    def bin_centers(self) -> FloatArray:
        axes = [self.origin[i] + self.bin_size * np.arange(self.shape[i]) for i in range(3)]
        grid = np.meshgrid(*axes, indexing="ij")
        return np.stack(grid, axis=-1)

    def index_at(self, points: ArrayLike) -> FloatArray:
        """Trilinearly interpolated index at points ``(..., 3)``."""
        p = np.asarray(points, dtype=float)
        return np.asarray(self._interp(p.reshape(-1, 3))[:, 0].reshape(p.shape[:-1]))

    def gradient_at(self, points: ArrayLike) -> FloatArray:
        """Interpolated gradient of the index field ``(..., 3)`` (per metre)."""
        p = np.asarray(points, dtype=float)
        return np.asarray(self._interp(p.reshape(-1, 3))[:, 1:].reshape(p.shape))

    def seed(self, point: ArrayLike) -> FloatArray | None:
        """Stored joints of the best reachable bin among the nearest bin and its neighbours."""
        joints, ok = self.seeds(as_vector(point)[None, :])
        return joints[0] if ok[0] else None

    @cached_property
    def _offsets(self) -> NDArray[np.intp]:
        # The nearest bin and its 26 neighbours, in the row-major order of a block scan.
        return np.array(list(itertools.product((-1, 0, 1), repeat=3)), dtype=np.intp)

    @cached_property
    def _max_index(self) -> float:
        return max(float(self.index.max()), 1e-300)

    def seeds(self, points: ArrayLike) -> tuple[FloatArray, NDArray[np.bool_]]:
        """:meth:`seed` for points ``(N, 3)``: joints ``(N, 4)`` and which points have one.

        Among the nearest bin and its 26 neighbours, the closest reachable one (distance rounded
        to a thousandth of a bin), ties broken by the larger index.
        """
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        shape = np.array(self.shape)
        idx = np.rint((p - self.origin) / self.bin_size).astype(np.intp)[:, None, :]
        idx = idx + self._offsets[None]
        valid = np.all((idx >= 0) & (idx < shape), axis=-1)
        idx = np.clip(idx, 0, shape - 1)
        values = self.index[idx[..., 0], idx[..., 1], idx[..., 2]]
        valid &= values > 0
        dist = np.linalg.norm(self.origin + idx * self.bin_size - p[:, None, :], axis=-1)
        # Rounded distances differ by ≥ 1e-3 bins, so scaled by 1e4 they outweigh the index term.
        key = np.round(dist / self.bin_size, 3) * 1e4 - values / self._max_index
        key[~valid] = np.inf
        best = np.argmin(key, axis=1)
        rows = np.arange(len(p))
        ok = np.isfinite(key[rows, best])
        chosen = idx[rows, best]
        joints = np.asarray(self.joints[chosen[:, 0], chosen[:, 1], chosen[:, 2]], dtype=float)
        joints[~ok] = np.nan
        return joints, ok

    def solve_arrays(
        self, finger: FingerModel, points: ArrayLike, *, tol: float = 1e-6
    ) -> tuple[NDArray[np.bool_], FloatArray, FloatArray, FloatArray]:
        """:meth:`solve` for points ``(N, 3)`` at once, as arrays: reachable ``(N,)``, joints
        ``(N, 4)``, weighted index ``(N,)`` (0 where not reachable) and residual ``(N,)``."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        seeds, ok = self.seeds(p)
        joints = np.full((len(p), 4), np.nan)
        residual = np.full(len(p), math.inf)
        index = np.zeros(len(p))
        if ok.any():
            joints[ok], residual[ok] = finger.refine_many(p[ok], seeds[ok], tol=tol * 0.1)
            index[ok] = finger.weighted_index(joints[ok])
        reachable = ok & (residual <= tol) & (index > 0)
        return reachable, joints, np.where(reachable, index, 0.0), residual

    def kernel_arguments(self, finger: FingerModel) -> kernel_args.ReachArrays:
        """What :func:`mansoc.domain._bindings.reach_rows` needs of this model and ``finger``
        (writable copies, made once: the kernels take one array type)."""
        known = self._kernel_arguments.get(finger)
        if known is None:
            known = kernel_args.ReachArrays(
                np.array(self.origin),
                self.bin_size,
                self._grid_index,
                self._grid_joints,
                self._max_index,
                kernel_args.FingerArrays.of(finger),
            )
            self._kernel_arguments[finger] = known
        return known

    @cached_property
    def _grid_index(self) -> FloatArray:
        return np.require(self.index, float, ["C", "W"])

    @cached_property
    def _grid_joints(self) -> FloatArray:
        return np.require(self.joints, float, ["C", "W"])

    def solve_many(
        self, finger: FingerModel, points: ArrayLike, *, tol: float = 1e-6
    ) -> list[FingerSolution]:
        """:meth:`solve` for points ``(N, 3)`` at once."""
        reachable, joints, index, residual = self.solve_arrays(finger, points, tol=tol)
        return [
            FingerSolution(bool(reachable[i]), joints[i], float(index[i]), float(residual[i]))
            for i in range(len(reachable))
        ]

    def solve(self, finger: FingerModel, point: ArrayLike, *, tol: float = 1e-6) -> FingerSolution:
        """Joints placing the fingertip at ``point``: stored solution + Newton refinement."""
        return self.solve_many(finger, as_vector(point)[None, :], tol=tol)[0]


def _grid_bounds(finger: FingerModel, bin_size: float) -> tuple[FloatArray, tuple[int, int, int]]:
    rng = np.random.default_rng(0)
    theta = rng.uniform(finger.joint_min, finger.joint_max, size=(20000, 4))
    corners = np.array(np.meshgrid(*zip(finger.joint_min, finger.joint_max, strict=True)))
    theta = np.concatenate([theta, corners.reshape(4, -1).T])
    pts = finger.fk(theta)
    lo = np.floor(pts.min(axis=0) / bin_size) - 1
    hi = np.ceil(pts.max(axis=0) / bin_size) + 1
    shape = (hi - lo + 1).astype(int)
    return lo * bin_size, (int(shape[0]), int(shape[1]), int(shape[2]))


def build_workspace(
    finger: FingerModel,
    bin_size: float = DEFAULT_BIN,
    *,
    samples: int = DEFAULT_SAMPLES,
    on_progress: ProgressCallback | None = None,
) -> WorkspaceModel:
    """Compute the workspace model of ``finger``, vectorised in chunks.

    ``on_progress(done, total)`` is called after each chunk.
    """
    if not (math.isfinite(bin_size) and bin_size > 0):
        raise ValueError("bin size must be positive")
    origin, shape = _grid_bounds(finger, bin_size)
    axes = [origin[i] + bin_size * np.arange(shape[i]) for i in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    # Bins farther from the first flexion axis than the chain can stretch are skipped.
    radial = np.hypot(centres[:, 0], centres[:, 1])
    near = np.minimum(
        np.hypot(radial - finger.abduction_offset, centres[:, 2]),
        np.hypot(radial + finger.abduction_offset, centres[:, 2]),
    )
    todo = np.flatnonzero(near <= float(finger.links.sum()) + bin_size)
    index = np.zeros(centres.shape[0])
    joints = np.full((centres.shape[0], 4), np.nan)
    total = todo.size
    for start in range(0, total, _CHUNK):
        sel = todo[start : start + _CHUNK]
        j, ix = _best_solutions(finger, centres[sel], samples)
        index[sel] = ix
        joints[sel] = np.where(ix[:, None] > 0, j, np.nan)
        if on_progress is not None:
            on_progress(min(start + _CHUNK, total), total)
    return WorkspaceModel(
        key=workspace_key(finger, bin_size, samples),
        origin=origin,
        bin_size=bin_size,
        index=index.reshape(shape),
        joints=joints.reshape((*shape, 4)),
    )
