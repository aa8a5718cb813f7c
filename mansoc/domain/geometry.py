"""Rigid transforms and frames.

A :class:`Transform` is the pose of a child frame in a parent frame: ``T_parent_child`` maps
coordinates in the child frame to coordinates in the parent frame. Rotations are handled by
``scipy.spatial.transform.Rotation``; the matrix is stored so composition stays a plain product.
Names follow the ``T_a_b`` convention throughout mansoc (pose of b in a).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "Rows",
    "Transform",
    "as_vector",
    "axis_rotation",
    "cross",
    "quaternion_matrix",
    "quaternion_rows",
    "skew",
    "turn_about_z",
]

FloatArray = NDArray[np.float64]


def as_vector(values: ArrayLike, size: int = 3) -> FloatArray:
    """``values`` as a read-only float vector of length ``size``."""
    out = np.array(values, dtype=float).reshape(-1)
    if out.shape != (size,):
        raise ValueError(f"expected {size} numbers, got {out.size}")
    out.setflags(write=False)
    return out


def cross(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """``a × b`` over the last axis (length 3), broadcasting the rest — ``np.cross`` without
    its general-axis bookkeeping, which dominates for the small arrays of the inner loops."""
    x = np.asarray(a, dtype=float)
    y = np.asarray(b, dtype=float)
    out = np.empty(np.broadcast_shapes(x.shape, y.shape))
    out[..., 0] = x[..., 1] * y[..., 2] - x[..., 2] * y[..., 1]
    out[..., 1] = x[..., 2] * y[..., 0] - x[..., 0] * y[..., 2]
    out[..., 2] = x[..., 0] * y[..., 1] - x[..., 1] * y[..., 0]
    return out


def turn_about_z(rotation: ArrayLike) -> float:
    """The angle (rad, in (−π, π]) a rotation turns the x axis about z: a body's turn about its
    own z axis, whatever it tilts by."""
    r = np.asarray(rotation, dtype=float)
    return math.atan2(float(r[1, 0]), float(r[0, 0]))


Rows = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


def quaternion_rows(xyzw: Sequence[float]) -> Rows:
    """:func:`quaternion_matrix` as three rows of plain floats (for a hand state's few
    products, where numpy's per-call cost is most of the work)."""
    if len(xyzw) != 4:
        raise ValueError(f"a quaternion has 4 numbers, got {len(xyzw)}")
    x, y, z, w = map(float, xyzw)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not (norm > 0.0 and math.isfinite(norm)):
        raise ValueError("a quaternion must be finite and non-zero")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )


def quaternion_matrix(xyzw: ArrayLike) -> FloatArray:
    """The rotation matrix of a quaternion ``(x, y, z, w)``, normalised first (a zero or
    non-finite one is a ValueError) — what scipy's ``Rotation.from_quat(q).as_matrix()``
    gives, in closed form: the sensed object pose is read at the hand's 500 Hz."""
    return np.array(quaternion_rows(np.asarray(xyzw, dtype=float).reshape(-1).tolist()))


def axis_rotation(axis: int, angle: float) -> FloatArray:
    """The rotation matrix by ``angle`` about coordinate axis ``axis`` (0, 1, 2: x, y, z), in
    closed form (scipy's Rotation costs more than the rest of a control step's geometry)."""
    c, s = math.cos(angle), math.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    rot = np.eye(3)
    rot[i, i] = rot[j, j] = c
    rot[j, i], rot[i, j] = s, -s
    return rot


def skew(v: ArrayLike) -> FloatArray:
    """The cross-product matrix ``[v]x`` with ``skew(a) @ b == cross(a, b)``."""
    x, y, z = np.asarray(v, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@dataclass(frozen=True, eq=False)
class Transform:
    """A rigid transform: ``p_parent = rotation @ p_child + translation``."""

    rotation: FloatArray = field(default_factory=lambda: np.eye(3))
    translation: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        rot = np.array(self.rotation, dtype=float)
        if rot.shape != (3, 3):
            raise ValueError("rotation must be a 3x3 matrix")
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
            raise ValueError("rotation must be a proper orthonormal matrix")
        rot.setflags(write=False)
        object.__setattr__(self, "rotation", rot)
        object.__setattr__(self, "translation", as_vector(self.translation))

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def _trusted(cls, rotation: FloatArray, translation: FloatArray) -> Transform:
        """From parts already known to be valid (products and inverses of transforms): skips
        the orthonormality check, which dominates the cost of composing transforms."""
        out = object.__new__(cls)
        rotation.setflags(write=False)
        translation.setflags(write=False)
        object.__setattr__(out, "rotation", rotation)
        object.__setattr__(out, "translation", translation)
        return out

    @classmethod
    def unchecked(cls, rotation: ArrayLike, translation: ArrayLike) -> Transform:
        """From parts valid by construction (a product of rotation matrices, a transform's own
        arrays), copied: the orthonormality check, which holds to round-off, is skipped."""
        return cls._trusted(np.array(rotation, dtype=float), np.array(translation, dtype=float))

    @classmethod
    def about_axis(cls, axis: int, angle: float) -> Transform:
        """The rotation by ``angle`` about coordinate axis ``axis`` through the origin."""
        return cls._trusted(axis_rotation(axis, angle), np.zeros(3))

    @classmethod
    def identity(cls) -> Transform:
        return cls()

    @classmethod
    def from_rotation(cls, rotation: Rotation, translation: ArrayLike = (0, 0, 0)) -> Transform:
        return cls(rotation.as_matrix(), np.asarray(translation, dtype=float))

    @classmethod
    def from_xyz_rpy(
        cls, xyz: ArrayLike = (0, 0, 0), rpy: ArrayLike = (0, 0, 0), *, degrees: bool = False
    ) -> Transform:
        """URDF convention: roll, pitch, yaw about the fixed x, y, z axes (``R = Rz Ry Rx``)."""
        rot = Rotation.from_euler("xyz", np.asarray(rpy, dtype=float), degrees=degrees)
        return cls.from_rotation(rot, xyz)

    @classmethod
    def from_quaternion(cls, xyzw: ArrayLike, translation: ArrayLike = (0, 0, 0)) -> Transform:
        return cls._trusted(quaternion_matrix(xyzw), as_vector(translation).copy())

    @classmethod
    def from_matrix(cls, matrix: ArrayLike) -> Transform:
        m = np.asarray(matrix, dtype=float)
        if m.shape != (4, 4):
            raise ValueError("a homogeneous transform is a 4x4 matrix")
        if not np.allclose(m[3], [0, 0, 0, 1]):
            raise ValueError("the last row of a homogeneous transform must be [0, 0, 0, 1]")
        return cls(m[:3, :3], m[:3, 3])

    # -- views --------------------------------------------------------------------------------
    @property
    def matrix(self) -> FloatArray:
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation
        return m

    @property
    def quaternion_xyzw(self) -> FloatArray:
        # A Transform's rotation is proper orthonormal (checked when made, or a product of such):
        # scipy's re-orthogonalisation would be most of the cost.
        q = Rotation.from_matrix(self.rotation, assume_valid=True).as_quat()
        return np.asarray(q if q[3] >= 0 else -q, dtype=float)

    def rpy(self, *, degrees: bool = False) -> FloatArray:
        return np.asarray(
            Rotation.from_matrix(self.rotation).as_euler("xyz", degrees=degrees), dtype=float
        )

    # -- algebra ------------------------------------------------------------------------------
    def __matmul__(self, other: Transform) -> Transform:
        return Transform._trusted(
            self.rotation @ other.rotation, self.rotation @ other.translation + self.translation
        )

    def inverse(self) -> Transform:
        rt = np.array(self.rotation.T)
        return Transform._trusted(rt, -rt @ self.translation)

    def apply(self, points: ArrayLike) -> FloatArray:
        """Map points (``(3,)`` or ``(n, 3)``) from the child frame to the parent frame."""
        p = np.asarray(points, dtype=float)
        return np.asarray(p @ self.rotation.T + self.translation, dtype=float)

    def apply_vector(self, vectors: ArrayLike) -> FloatArray:
        """Rotate free vectors (directions, forces) from the child frame to the parent frame."""
        return np.asarray(np.asarray(vectors, dtype=float) @ self.rotation.T, dtype=float)

    def displaced(self, twist: ArrayLike) -> Transform:
        """This pose moved by a small displacement ``(dx, dy, dz, rx, ry, rz)`` in the parent frame.

        The rotation part is a rotation vector about the child origin; this is the virtual
        displacement of the Hand Prerogative.
        """
        d = as_vector(twist, 6)
        turn = np.flatnonzero(d[3:])
        if turn.size == 0:
            rot = np.array(self.rotation)
        elif turn.size == 1:  # about one axis (the virtual displacements): in closed form
            axis = int(turn[0])
            rot = axis_rotation(axis, float(d[3 + axis])) @ self.rotation
        else:
            rot = Rotation.from_rotvec(np.array(d[3:])).as_matrix() @ self.rotation
        return Transform._trusted(rot, self.translation + d[:3])

    def is_close(self, other: Transform, atol: float = 1e-9) -> bool:
        return bool(
            np.allclose(self.rotation, other.rotation, atol=atol)
            and np.allclose(self.translation, other.translation, atol=atol)
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "position": [float(x) for x in self.translation],
            "quaternion_xyzw": [float(x) for x in self.quaternion_xyzw],
        }
