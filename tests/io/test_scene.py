"""Scene geometry helpers: the quaternion that turns a primitive's axis onto a direction."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mansoc.io.scene import align_quaternion

unit = st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
    lambda v: float(np.linalg.norm(v)) > 0.1
)


@given(unit, unit)
def test_align_turns_the_axis_onto_the_direction(axis: list[float], direction: list[float]) -> None:
    q = align_quaternion(axis, direction)
    rot = Rotation.from_quat(q)
    a = np.array(axis) / np.linalg.norm(axis)
    d = np.array(direction) / np.linalg.norm(direction)
    np.testing.assert_allclose(rot.apply(a), d, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(q), 1.0, atol=1e-12)


def test_align_antiparallel() -> None:
    rot = Rotation.from_quat(align_quaternion((1, 0, 0), (-1, 0, 0)))
    np.testing.assert_allclose(rot.apply([1, 0, 0]), [-1, 0, 0], atol=1e-12)
