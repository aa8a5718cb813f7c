from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mansoc.domain.geometry import (
    Transform,
    axis_rotation,
    quaternion_matrix,
    skew,
    turn_about_z,
)

angles = st.floats(-np.pi, np.pi, allow_nan=False)
coords = st.floats(-2.0, 2.0, allow_nan=False)


@given(st.tuples(coords, coords, coords), st.tuples(angles, angles, angles))
def test_inverse_composes_to_identity(xyz: tuple[float, ...], rpy: tuple[float, ...]) -> None:
    t = Transform.from_xyz_rpy(xyz, rpy)
    assert (t @ t.inverse()).is_close(Transform.identity(), atol=1e-9)
    p = np.array([0.3, -0.2, 0.1])
    np.testing.assert_allclose(t.inverse().apply(t.apply(p)), p, atol=1e-12)


@given(st.tuples(coords, coords, coords, coords).filter(lambda q: sum(c * c for c in q) > 1e-6))
def test_quaternion_matrix_is_scipys(q: tuple[float, float, float, float]) -> None:
    # Unnormalised quaternions too: both normalise first.
    np.testing.assert_allclose(
        quaternion_matrix(q), Rotation.from_quat(np.array(q)).as_matrix(), atol=1e-12
    )


@pytest.mark.parametrize("bad", [[0, 0, 0, 0], [0, 0, float("nan"), 1], [0, 0, 1]])
def test_quaternion_matrix_refuses_what_is_not_a_rotation(bad: list[float]) -> None:
    with pytest.raises(ValueError, match="quaternion"):
        quaternion_matrix(bad)


def test_rpy_is_urdf_fixed_axis_order() -> None:
    # Yaw 90° about z maps x to y; roll then yaw: R = Rz Ry Rx.
    t = Transform.from_xyz_rpy((1, 2, 3), (0, 0, 90), degrees=True)
    np.testing.assert_allclose(t.apply_vector([1, 0, 0]), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(t.apply([0, 0, 0]), [1, 2, 3])
    t2 = Transform.from_xyz_rpy((0, 0, 0), (90, 0, 90), degrees=True)
    # Rx(90) takes y to z, then Rz(90) leaves z: y -> z.
    np.testing.assert_allclose(t2.apply_vector([0, 1, 0]), [0, 0, 1], atol=1e-12)


def test_matrix_round_trip_and_quaternion_sign() -> None:
    t = Transform.from_xyz_rpy((0.1, 0.2, 0.3), (0.4, -0.5, 2.9))
    assert Transform.from_matrix(t.matrix).is_close(t)
    assert t.quaternion_xyzw[3] >= 0
    assert Transform.from_quaternion(t.quaternion_xyzw, t.translation).is_close(t)


def test_displaced_moves_translation_and_rotates_about_child_origin() -> None:
    t = Transform.from_xyz_rpy((1, 0, 0))
    d = t.displaced([0, 0, 0.5, 0, 0, np.pi / 2])
    np.testing.assert_allclose(d.translation, [1, 0, 0.5])
    np.testing.assert_allclose(d.apply_vector([1, 0, 0]), [0, 1, 0], atol=1e-12)


def test_rejects_improper_rotation() -> None:
    with pytest.raises(ValueError, match="orthonormal"):
        Transform(np.diag([1.0, 1.0, -1.0]), np.zeros(3))


def test_skew_is_cross_product() -> None:
    a, b = np.array([1.0, 2.0, 3.0]), np.array([-0.5, 0.1, 2.0])
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b))


@given(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5))
def test_turn_about_z_ignores_a_tilt_about_the_body_x(angle: float, tilt: float) -> None:
    r = axis_rotation(2, angle) @ axis_rotation(0, tilt)
    assert abs(turn_about_z(r) - angle) < 1e-12
