from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mansoc.domain.finger import FingerModel


def joints(finger: FingerModel) -> st.SearchStrategy[np.ndarray]:
    lo, hi = finger.joint_min, finger.joint_max
    return st.tuples(*(st.floats(float(a), float(b)) for a, b in zip(lo, hi, strict=True))).map(
        np.array
    )


def test_straight_finger_reaches_full_length(finger: FingerModel) -> None:
    np.testing.assert_allclose(finger.fk(np.zeros(4)), [finger.reach, 0, 0], atol=1e-15)
    # Abduction by 90° swings the straight finger onto +y; flexion by 90° points it along +z.
    np.testing.assert_allclose(finger.fk([np.pi / 2, 0, 0, 0]), [0, finger.reach, 0], atol=1e-15)
    tip = finger.fk([0, np.pi / 2, 0, 0])
    np.testing.assert_allclose(tip, [finger.abduction_offset, 0, finger.links.sum()], atol=1e-15)


def test_joint_points_end_at_the_fingertip(finger: FingerModel) -> None:
    th = np.radians([10, 30, 40, 20])
    pts = finger.joint_points(th)
    np.testing.assert_allclose(pts[-1], finger.fk(th))
    np.testing.assert_allclose(np.linalg.norm(np.diff(pts[1:], axis=0), axis=1), finger.links)


def test_jacobian_matches_finite_differences(finger: FingerModel) -> None:
    @given(joints(finger))
    def check(th: np.ndarray) -> None:
        h = 1e-6
        numeric = np.stack(
            [(finger.fk(th + h * e) - finger.fk(th - h * e)) / (2 * h) for e in np.eye(4)], axis=1
        )
        np.testing.assert_allclose(finger.jacobian(th), numeric, atol=1e-8)

    check()


def _fd_jacobian(finger: FingerModel, th: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """The fingertip's Jacobian by central differences of ``fk``: a reference that shares
    nothing with the analytic one."""
    return np.stack(
        [(finger.fk(th + h * e) - finger.fk(th - h * e)) / (2 * h) for e in np.eye(4)], axis=1
    )


def _weight(finger: FingerModel, th: np.ndarray) -> float:
    """The raised-cosine weight written out again from its definition."""
    s = sum(
        ((t - n) / (hi - lo)) ** 2
        for t, n, lo, hi in zip(
            th, finger.joint_nominal, finger.joint_min, finger.joint_max, strict=True
        )
    )
    return (np.cos(np.pi * s) + 1.0) / 2.0 if s <= 1.0 else 0.0


def test_pcas_are_scaled_orthonormal_axes(finger: FingerModel) -> None:
    """σ_i u_i as columns: orthogonal, longest first, and P Pᵀ = J Jᵀ of the finite-difference
    Jacobian (U Σ² Uᵀ), whatever SVD the code uses."""

    @given(joints(finger))
    def check(th: np.ndarray) -> None:
        pca = finger.pcas(th)
        jac = _fd_jacobian(finger, th)
        np.testing.assert_allclose(pca @ pca.T, jac @ jac.T, atol=1e-9)
        gram = pca.T @ pca
        np.testing.assert_allclose(gram - np.diag(np.diag(gram)), 0.0, atol=1e-12)
        norms = np.linalg.norm(pca, axis=0)
        assert bool(np.all(np.diff(norms) <= 1e-12))

    check()


def test_raised_cosine_weight(finger: FingerModel) -> None:
    nom = finger.joint_nominal
    assert float(finger.joint_limit_weight(nom)) == pytest.approx(1.0)
    span = finger.joint_max - finger.joint_min
    # s = 1/2 → W = (cos(π/2) + 1)/2 = 1/2.
    th = nom + np.array([np.sqrt(0.5) * span[0], 0, 0, 0])
    assert float(finger.strain(th)) == pytest.approx(0.5)
    assert float(finger.joint_limit_weight(th)) == pytest.approx(0.5)
    # Beyond s = 1 the weight stays 0 (the bare cosine would rise again).
    far = nom + 1.2 * span
    assert float(finger.strain(far)) > 1
    assert float(finger.joint_limit_weight(far)) == 0.0


def test_weighted_index_is_product_of_weighted_singular_values(finger: FingerModel) -> None:
    """``W³ √det(J Jᵀ)`` with the finite-difference Jacobian and the weight written out again:
    the index from its definition, not from the code's SVD."""

    @given(joints(finger))
    def check(th: np.ndarray) -> None:
        jac = _fd_jacobian(finger, th)
        w = _weight(finger, th)
        reference = w**3 * np.sqrt(max(np.linalg.det(jac @ jac.T), 0.0))
        assert float(finger.weighted_index(th)) == pytest.approx(reference, rel=1e-6, abs=1e-12)
        assert float(finger.joint_limit_weight(th)) == pytest.approx(w, abs=1e-12)
        np.testing.assert_allclose(
            np.prod(np.linalg.norm(finger.weighted_pcas(th), axis=0)),
            reference,
            rtol=1e-6,
            atol=1e-12,
        )

    check()


def test_the_index_weights_by_the_cube(finger: FingerModel) -> None:
    """W³, not W² or W: at s = 1/2 (W = 1/2) the index is an eighth of the unweighted one."""
    nom = np.array(finger.joint_nominal, dtype=float)
    span = finger.joint_max - finger.joint_min
    th = nom + np.array([np.sqrt(0.5) * span[0], 0, 0, 0])
    assert float(finger.joint_limit_weight(th)) == pytest.approx(0.5)
    assert float(finger.weighted_index(th)) == pytest.approx(float(finger.manipulability(th)) / 8)


@given(arrays(np.float64, 4, elements=st.floats(-10, 10)))
def test_no_nan_anywhere_including_singular_postures(th: np.ndarray) -> None:
    from mansoc.config import load_hand_model
    from tests.conftest import CONFIGS

    f = load_hand_model(CONFIGS / "hands" / "utah_mit.yaml").finger("index").model
    for value in (f.weighted_index(th), f.pcas(th), f.manipulability(th)):
        assert np.all(np.isfinite(value))
    assert float(f.weighted_index(th)) >= 0


def test_stretched_finger_is_singular(finger: FingerModel) -> None:
    assert float(finger.manipulability(np.zeros(4))) == pytest.approx(0.0, abs=1e-12)


def test_refine_reaches_nearby_targets(finger: FingerModel) -> None:
    th = np.radians([5, 30, 40, 30])
    goal = finger.fk(th) + np.array([0.004, -0.003, 0.002])
    res = finger.refine(goal, th)
    assert res.converged
    assert res.residual < 1e-7
    assert bool(finger.within_limits(res.joints))


def test_refine_reports_unreachable(finger: FingerModel) -> None:
    res = finger.refine([1.0, 0, 0], finger.joint_nominal)
    assert not res.converged
    assert res.residual > 0.5


def test_vectorised_over_leading_axes(finger: FingerModel) -> None:
    th = np.tile(finger.joint_nominal, (2, 3, 1))
    assert finger.fk(th).shape == (2, 3, 3)
    assert finger.jacobian(th).shape == (2, 3, 3, 4)
    assert finger.weighted_index(th).shape == (2, 3)


def test_model_validation() -> None:
    with pytest.raises(ValueError, match="nominal"):
        FingerModel(np.ones(3), 0.0, np.zeros(4), np.ones(4), np.full(4, 2.0))
    with pytest.raises(ValueError, match="joint_max"):
        FingerModel(np.ones(3), 0.0, np.ones(4), np.zeros(4), np.ones(4))


def test_scalar_fast_path_matches_the_vectorised_kinematics(finger: FingerModel) -> None:
    @given(joints(finger))
    def check(th: np.ndarray) -> None:
        tip, jac = finger.tip_and_jacobian(th)
        np.testing.assert_allclose(tip, finger.fk(th), atol=1e-15)
        np.testing.assert_allclose(jac, finger.jacobian(th), atol=1e-15)

    check()
