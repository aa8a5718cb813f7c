from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mansoc.domain.contact import (
    ContactModel,
    Frictionless,
    PointContactWithFriction,
    contact_wrench_derivatives,
    contact_wrenches,
    wrench_basis,
    wrench_matrix,
    wrenches_of_forces,
)
from mansoc.domain.grasp import GraspObject
from mansoc.domain.objects import Cylinder, Sphere
from tests.strategies import Surface, grasps

R = 0.0508
us = st.floats(-np.pi, np.pi, allow_nan=False)


def test_five_columns_of_figure_2() -> None:
    f = Cylinder(R).frame(0.0, 0.0)
    forces = PointContactWithFriction(0.5).forces(f)
    expected = [[-1, 0, 0], [-1, 0.5, 0], [-1, -0.5, 0], [-1, 0, 0.5], [-1, 0, -0.5]]
    np.testing.assert_allclose(forces, expected, atol=1e-15)


def test_wrench_is_force_and_scaled_moment() -> None:
    f = Cylinder(R).frame(0.0, 0.02)
    w = contact_wrenches(f, PointContactWithFriction(0.5), torque_scale=R)
    p = np.array([R, 0, 0.02])
    for k, force in enumerate(PointContactWithFriction(0.5).forces(f)):
        np.testing.assert_allclose(w[:3, k], force)
        np.testing.assert_allclose(w[3:, k], np.cross(p, force) / R)


def test_torque_scale_and_centre_change_the_moment() -> None:
    f = Cylinder(R).frame(np.pi / 2, 0.0)
    model = PointContactWithFriction(0.5)
    w1 = contact_wrenches(f, model, torque_scale=R)
    w2 = contact_wrenches(f, model, torque_scale=2 * R)
    np.testing.assert_allclose(w2[3:], w1[3:] / 2)
    w3 = contact_wrenches(f, model, torque_scale=R, center=f.p)
    np.testing.assert_allclose(w3[3:], 0.0, atol=1e-15)


@pytest.mark.parametrize("shape", [Cylinder(R), Sphere(R)])
@given(u=us, v=st.floats(-1.2, 1.2, allow_nan=False))
def test_derivative_wrenches_match_finite_differences(shape: object, u: float, v: float) -> None:
    surface = shape  # type: ignore[assignment]
    model = PointContactWithFriction(0.4)
    f = surface.frame(u, v)  # type: ignore[attr-defined]
    centre = (0.01, -0.02, 0.03)  # about a point other than the origin: the arm is p - c
    dwu, dwv = contact_wrench_derivatives(f, model, R, centre)
    h = 1e-6

    def w(uu: float, vv: float) -> np.ndarray:
        frame = surface.frame(uu, vv)  # type: ignore[attr-defined]
        return contact_wrenches(frame, model, R, centre)

    np.testing.assert_allclose(dwu, (w(u + h, v) - w(u - h, v)) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(dwv, (w(u, v + h) - w(u, v - h)) / (2 * h), atol=1e-6)


def test_contact_system_matrix_and_basis() -> None:
    obj = GraspObject.with_friction(Cylinder(R), 0.5)
    cs = obj.contacts([0.0, np.pi], [0.0, 0.0])
    w = cs.matrix
    assert w.shape == (6, 10)
    np.testing.assert_allclose(w[:, 5:], cs.wrenches[1])
    b = wrench_basis(w)
    assert b.shape == (6, 5)
    # The pair cannot make a torque about x (the line through both contacts).
    np.testing.assert_allclose(b[3], 0.0, atol=1e-12)


@given(grasps(min_size=1, max_size=8))
def test_basis_is_orthonormal_and_spans_w(
    grasp: tuple[Surface, np.ndarray, np.ndarray, float],
) -> None:
    """Any sphere or cylinder, 1-8 contacts anywhere on it, any friction."""
    surface, u, v, mu = grasp
    obj = GraspObject.with_friction(surface, mu)
    w = obj.contacts(u, v).matrix
    b = wrench_basis(w)
    np.testing.assert_allclose(b.T @ b, np.eye(b.shape[1]), atol=1e-10)
    # Projecting W onto the basis loses nothing.
    np.testing.assert_allclose(b @ (b.T @ w), w, atol=1e-10)
    assert b.shape[1] == np.linalg.matrix_rank(w, tol=1e-9 * np.linalg.norm(w, 2))


def test_frictionless_model() -> None:
    f = Cylinder(R).frame(np.array([0.0, np.pi]), np.zeros(2))
    w = contact_wrenches(f, Frictionless(), R)
    assert w.shape == (2, 6, 1)
    assert wrench_basis(wrench_matrix(w)).shape[1] == 1


def test_rejects_negative_friction() -> None:
    with pytest.raises(ValueError, match="friction"):
        PointContactWithFriction(-0.1)


def test_a_model_says_how_many_columns_its_wrenches_have() -> None:
    f = Cylinder(R).frame(np.array([0.0, 1.0]), np.zeros(2))
    for model in (PointContactWithFriction(0.5), Frictionless()):
        w = contact_wrenches(f, model, R)
        assert model.n_columns == w.shape[-1]
        assert set(model.edge_columns) <= set(range(model.n_columns))
    assert PointContactWithFriction(0.5).n_columns == 5
    assert PointContactWithFriction(0.5).edge_columns == (1, 2, 3, 4)  # the pyramid's edges


def test_the_basis_of_no_wrench_is_empty() -> None:
    for w in (np.zeros((6, 0)), np.zeros((6, 5)), np.zeros((6, 1))):
        assert wrench_basis(w).shape == (6, 0)


def test_the_default_centre_is_the_origin() -> None:
    # A force (1, 2, 3) at (1, -1, 2): moment (1, -1, 2) × (1, 2, 3) = (-7, -1, 3), over ρ.
    w = wrenches_of_forces(np.array([[1.0, 2.0, 3.0]]), np.array([1.0, -1.0, 2.0]), 0.5)
    np.testing.assert_array_equal(w[:, 0], [1, 2, 3, -14, -2, 6])
    f = Cylinder(R).frame(0.3, 0.01)
    model = PointContactWithFriction(0.5)
    np.testing.assert_array_equal(
        contact_wrenches(f, model, R), contact_wrenches(f, model, R, (0.0, 0.0, 0.0))
    )
    for default, explicit in zip(
        contact_wrench_derivatives(f, model, R),
        contact_wrench_derivatives(f, model, R, (0.0, 0.0, 0.0)),
        strict=True,
    ):
        np.testing.assert_array_equal(default, explicit)


def test_the_models_are_contact_models_and_frozen() -> None:
    for model in (PointContactWithFriction(0.5), Frictionless()):
        assert isinstance(model, ContactModel)
        with pytest.raises(dataclasses.FrozenInstanceError):
            model.friction = 0.9  # type: ignore[misc]
    assert not isinstance(object(), ContactModel)
    assert Frictionless() == Frictionless()  # a value: no fields, all equal
    assert hash(Frictionless()) == hash(Frictionless())
    assert PointContactWithFriction(0.5) == PointContactWithFriction(0.5)
    assert Frictionless().friction == 0.0
    assert PointContactWithFriction(0.3).friction == 0.3


def test_a_wrench_matrix_is_kept_and_per_contact_wrenches_are_laid_side_by_side() -> None:
    columns = np.arange(6 * 4, dtype=float).reshape(6, 4)
    np.testing.assert_array_equal(wrench_matrix(columns), columns)
    per_contact = np.stack([columns, -columns, 2 * columns])  # (3, 6, 4)
    np.testing.assert_array_equal(
        wrench_matrix(per_contact), np.hstack([columns, -columns, 2 * columns])
    )


def test_the_rank_tolerance_is_relative_to_the_largest_singular_value() -> None:
    # Singular values 4, 2, 1, 1, 1 and one at exactly 1e-9 of the largest (scaled by powers
    # of two, so exactly), or just above, or well below.
    for scale in (2.0**-20, 0.5, 1.0, 2.0**20):
        at = np.diag([4, 2, 1, 1, 1, 4e-9]) * scale
        assert wrench_basis(at).shape == (6, 5), scale  # at the tolerance: not counted
        above = np.diag([4, 2, 1, 1, 1, 4.4e-9]) * scale
        assert wrench_basis(above).shape == (6, 6), scale
        below = np.diag([4, 2, 1, 1, 1, 1e-10]) * scale
        assert wrench_basis(below).shape == (6, 5), scale
