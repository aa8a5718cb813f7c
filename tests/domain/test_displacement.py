from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from mansoc.domain import kernels
from mansoc.domain.displacement import (
    finger_rates,
    follow_contact,
    follow_contacts,
    hand_step,
    index_gradient,
)
from mansoc.domain.finger import FingerModel
from mansoc.domain.geometry import Transform
from mansoc.domain.hand import Hand, HandModel
from mansoc.domain.workspace import WorkspaceModel

from .test_finger import joints

# Postures away from the joint limits' corners, where the index is smooth.
INNER = np.radians([[-10, 20, 30, 25], [5, 40, 60, 40], [15, 10, 80, 60], [0, 60, 40, 20]])


def test_index_gradient_matches_differences_of_the_svd_index(finger: FingerModel) -> None:
    """Against a five-point stencil of the SVD index at a step a hundred times larger (error
    O(h⁴), ~1e-14 here): a reference that is not the same central difference, held to 1e-6 of
    the gradient, away from the singular postures where √det(J Jᵀ) has a kink."""

    @given(joints(finger))
    def check(th: np.ndarray) -> None:
        assume(float(finger.manipulability(th)) > 1e-5)
        h = 1e-4
        steps = np.eye(4) * h
        f = finger.weighted_index
        numeric = (
            -f(th + 2 * steps) + 8 * f(th + steps) - 8 * f(th - steps) + f(th - 2 * steps)
        ) / (12 * h)
        grad = index_gradient(finger, th)
        scale = max(float(np.abs(numeric).max()), 1e-6)
        np.testing.assert_allclose(grad, numeric, rtol=0, atol=1e-6 * scale)

    check()


def test_rates_follow_the_tip_and_spend_the_rest_climbing_the_index(finger: FingerModel) -> None:
    """Postures across the joint ranges (away from the singular ones and the zero weight), any
    small tip velocity: the tip follows it, and the null motion only climbs the index."""
    small = st.floats(-0.001, 0.001)

    @given(joints(finger), st.tuples(small, small, small))
    def check(th: np.ndarray, velocity: tuple[float, float, float]) -> None:
        assume(float(finger.manipulability(th)) > 1e-4)
        assume(float(finger.joint_limit_weight(th)) > 0.1)
        v = np.array(velocity)
        plain = finger_rates(finger, th, v)
        climbing = finger_rates(finger, th, v, null_gain=0.02)
        j = finger.jacobian(th)
        # Damped least squares (λ = 1e-10 against J Jᵀ ≥ 1e-8 here) follows v closely.
        np.testing.assert_allclose(j @ plain, v, rtol=1e-4, atol=1e-9)
        np.testing.assert_allclose(
            j @ climbing, j @ plain, atol=1e-8
        )  # no tip motion (~1e-3 if it did)
        null = climbing - plain
        assert np.linalg.norm(null) <= 0.02 + 1e-12
        grad = index_gradient(finger, th)
        assert null @ grad >= -1e-12  # never downhill
        if np.linalg.norm(grad - j.T @ np.linalg.lstsq(j.T, grad, rcond=None)[0]) > 1e-6:
            assert null @ grad > 0  # uphill where the self-motion moves the index

    check()


def test_rates_are_the_damped_least_squares_inverse(finger: FingerModel) -> None:
    """Against the damped least-squares inverse from the SVD, Σ σ/(σ² + λ) u uᵀ v (λ = 1e-10):
    another factorisation than the code's solve. The damping's sign and size show at 2λ/σ², from
    ~1e-7 of the rates at typical postures to ~1e-4 near singular ones (σ_min down to 1e-3)."""

    @given(joints(finger), st.tuples(*[st.floats(-0.01, 0.01)] * 3))
    def check(th: np.ndarray, velocity: tuple[float, float, float]) -> None:
        v = np.array(velocity)
        j = finger.jacobian(th)
        u, s, vt = np.linalg.svd(j, full_matrices=False)
        assume(s[-1] > 1e-3)
        reference = vt.T @ ((s / (s**2 + 1e-10)) * (u.T @ v))
        # A rate that is 0 by symmetry is round-off in the SVD's reference (2.7e-15 of rates
        # 0.05 in a fresh-clone make test): absolute tolerance on the rates' scale.
        floor = 1e-12 * float(np.abs(reference).max()) + 1e-15
        np.testing.assert_allclose(finger_rates(finger, th, v), reference, rtol=1e-9, atol=floor)

    check()


def test_rates_have_no_nan_at_a_singular_posture(finger: FingerModel) -> None:
    straight = np.zeros(4)  # fully stretched: rank 2
    rates = finger_rates(finger, straight, [0.0, 0.0, 0.001], null_gain=0.02)
    assert np.all(np.isfinite(rates))


def test_batched_step_equals_one_finger_at_a_time(finger: FingerModel) -> None:
    """A row's step depends on its row alone (the rows reversed, or each alone, give the same
    joints); every row reaches its target; and the null-space climb ends no lower on the index
    than the same step without it."""
    small = st.floats(-0.004, 0.004)

    @given(st.tuples(small, small, small))
    def check(shift: tuple[float, float, float]) -> None:
        targets = finger.fk(INNER) + np.array(shift)
        joints_n, residuals = follow_contacts(finger, INNER, targets, null_gain=0.02)
        np.testing.assert_array_less(residuals, 1e-8)
        np.testing.assert_allclose(finger.fk(joints_n), targets, atol=1e-8)
        reversed_rows, _ = follow_contacts(finger, INNER[::-1], targets[::-1], null_gain=0.02)
        np.testing.assert_allclose(reversed_rows[::-1], joints_n, atol=1e-12)
        for th, target, row in zip(INNER, targets, joints_n, strict=True):
            one = follow_contact(finger, th, target, null_gain=0.02)
            assert one.converged
            np.testing.assert_allclose(one.joints, row, atol=1e-12)
        plain, _ = follow_contacts(finger, INNER, targets, null_gain=0.0)
        assert bool(np.all(finger.weighted_index(joints_n) >= finger.weighted_index(plain) - 1e-9))
        assert bool(np.any(np.abs(joints_n - plain) > 1e-6))  # the climb moved something

    check()


def test_one_finger_follows_without_climbing_by_default(finger: FingerModel) -> None:
    target = finger.fk(INNER[1]) + np.array([0.001, 0.0, -0.001])
    one = follow_contact(finger, INNER[1], target)
    plain, _ = follow_contacts(finger, INNER[1:2], target[None], null_gain=0.0)
    np.testing.assert_allclose(one.joints, plain[0], atol=1e-12)


def test_following_without_a_null_gain_is_following_with_none(finger: FingerModel) -> None:
    """The default is no null-space motion, on the compiled path and on the numpy path."""
    from mansoc.domain import kernels

    th = INNER
    targets = finger.fk(INNER) + 0.002
    for compiled in (True, False):
        with kernels.using(compiled):
            default = follow_contacts(finger, th, targets)
            none = follow_contacts(finger, th, targets, null_gain=0.0)
            climbing = follow_contacts(finger, th, targets, null_gain=0.05)
        np.testing.assert_array_equal(default[0], none[0])
        np.testing.assert_array_equal(default[1], none[1])
        assert not np.allclose(default[0], climbing[0], atol=1e-6)  # the gain is seen


def test_one_finger_follows_or_says_it_cannot(finger: FingerModel) -> None:
    th = INNER[1]
    near = follow_contact(finger, th, finger.fk(th) + np.array([0.001, -0.001, 0.0005]))
    assert near.converged
    assert near.residual < 1e-6
    beyond = finger.fk(np.zeros(4)) * 1.2  # 20 % past the stretched finger's reach
    far = follow_contact(finger, th, beyond)
    assert not far.converged
    assert far.residual > 0.01


def test_a_hand_step_onto_where_the_fingers_are_reports_them_as_they_are(
    utah_mit: HandModel, workspace: WorkspaceModel
) -> None:
    """Every fingertip asked to stay where it is (no climb): the joints stay, the residuals are
    nil, and what is reported is each finger's own — its limits, its weight, ``W³ Π σ_i``
    and its joint points — in both paths; a tip moved out of reach is reported unreached."""
    hand = Hand(utah_mit, {name: workspace for name in utah_mit.finger_names})
    names = list(utah_mit.finger_names)
    frame = Transform.from_xyz_rpy((-0.085, -0.135, 0.0), (90, 0, 90), degrees=True)
    thetas = np.array([INNER[n % len(INNER)] for n in range(len(names))])
    points = hand.finger_points_many(names, frame, thetas)
    for compiled in (True, False):
        with kernels.using(compiled):
            step = hand_step(hand, names, frame, points[:, -1], thetas)
            far = points[:, -1].copy()
            far[0] += np.array([0.0, 0.0, 0.5])  # half a metre away: no posture reaches it
            unreached = hand_step(hand, names, frame, far, thetas)
        np.testing.assert_allclose(step.joints, thetas, rtol=0, atol=1e-9)
        assert np.all(step.residuals < 1e-9)
        assert step.within.all()
        for n, name in enumerate(names):
            model = utah_mit.finger(name).model
            assert step.weights[n] == pytest.approx(float(model.joint_limit_weight(thetas[n])))
            assert step.indices[n] == pytest.approx(float(model.weighted_index(thetas[n])))
        np.testing.assert_allclose(step.points, points, rtol=0, atol=1e-9)
        assert unreached.residuals[0] > 0.1
        assert np.all(unreached.residuals[1:] < 1e-9)
