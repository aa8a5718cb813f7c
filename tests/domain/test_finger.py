from __future__ import annotations

import dataclasses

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


def _model(**change: object) -> FingerModel:
    args: dict[str, object] = {
        "links": np.ones(3),
        "abduction_offset": 0.0,
        "joint_min": np.zeros(4),
        "joint_max": np.ones(4),
        "joint_nominal": np.full(4, 0.5),
    }
    args.update(change)
    return FingerModel(**args)  # type: ignore[arg-type]


def test_model_validation() -> None:
    with pytest.raises(ValueError, match="nominal"):
        _model(joint_nominal=np.full(4, 2.0))
    with pytest.raises(ValueError, match="nominal"):
        _model(joint_nominal=[0.5, 0.5, 0.5, -1e-3])
    with pytest.raises(ValueError, match="joint_max"):
        _model(joint_min=np.ones(4), joint_max=np.zeros(4))
    with pytest.raises(ValueError, match="joint_max"):  # an empty range, not only a reversed one
        _model(joint_max=[1.0, 1.0, 0.0, 1.0], joint_nominal=np.zeros(4))
    for links in ([1.0, 0.0, 1.0], [1.0, -0.5, 1.0], [1.0, np.inf, 1.0], [1.0, np.nan, 1.0]):
        with pytest.raises(ValueError, match="link lengths"):
            _model(links=links)
    for offset in (-0.5, -1e-3, np.inf, np.nan):
        with pytest.raises(ValueError, match="abduction offset"):
            _model(abduction_offset=offset)


def test_model_accepts_its_boundaries() -> None:
    # A nominal posture on either end of its range and a zero abduction offset are valid.
    assert _model(joint_nominal=np.zeros(4)).reach == 3.0
    assert _model(joint_nominal=np.ones(4), abduction_offset=0.0).reach == 3.0
    assert _model(abduction_offset=0.25).reach == 3.25


def test_model_stores_float_arrays_and_is_immutable() -> None:
    model = _model(links=[1, 2, 3], joint_min=[0, 0, 0, 0], joint_max=[1, 1, 1, 1])
    for field in ("links", "joint_min", "joint_max", "joint_nominal"):
        value = getattr(model, field)
        assert isinstance(value, np.ndarray)
        assert value.dtype == np.float64
    assert model.links.sum() == 6.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.abduction_offset = 1.0  # type: ignore[misc]
    # Identity semantics: caches key on the model, and its arrays have no truth value.
    assert {model: 1}[model] == 1
    assert model != _model(links=[1, 2, 3], joint_min=[0, 0, 0, 0], joint_max=[1, 1, 1, 1])
    res = model.refine(model.fk(model.joint_nominal), model.joint_nominal)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.residual = 1.0  # type: ignore[misc]
    assert {res: 1}[res] == 1


def test_distal_direction_is_the_last_phalange(finger: FingerModel) -> None:
    @given(joints(finger))
    def check(th: np.ndarray) -> None:
        points = finger.joint_points(th)
        last = points[-1] - points[-2]
        np.testing.assert_allclose(
            finger.distal_direction(th), last / np.linalg.norm(last), atol=1e-12
        )

    check()
    batch = np.stack([finger.joint_nominal, np.radians([10, 20, 30, 40])])
    points = finger.joint_points(batch)
    last = points[:, -1] - points[:, -2]
    np.testing.assert_allclose(
        finger.distal_direction(batch),
        last / np.linalg.norm(last, axis=-1, keepdims=True),
        atol=1e-12,
    )
    # Straight out along the base's x axis, then flexed by π/2 in total: straight up.
    np.testing.assert_allclose(finger.distal_direction(np.zeros(4)), [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(
        finger.distal_direction([0.3, 0.5, 0.6, np.pi / 2 - 1.1]),
        [0, 0, 1],
        atol=1e-12,
    )


def test_within_limits_includes_its_bounds_and_a_tolerance(finger: FingerModel) -> None:
    lo, hi = finger.joint_min, finger.joint_max
    assert bool(finger.within_limits(lo))
    assert bool(finger.within_limits(hi))
    assert bool(finger.within_limits(finger.joint_nominal))
    for k in range(4):
        step = np.zeros(4)
        step[k] = 1.0
        assert bool(finger.within_limits(hi + 0.5e-9 * step))
        assert bool(finger.within_limits(lo - 0.5e-9 * step))
        assert not bool(finger.within_limits(hi + 2e-9 * step))
        assert not bool(finger.within_limits(lo - 2e-9 * step))
        assert not bool(finger.within_limits(hi + 0.01 * step))
        assert not bool(finger.within_limits(lo - 0.01 * step))
        assert not bool(finger.within_limits(hi + 0.01 * step, tol=0.005))
        assert bool(finger.within_limits(hi + 0.01 * step, tol=0.02))
    out = finger.within_limits(np.stack([lo, hi + 1.0, finger.joint_nominal]))
    assert out.tolist() == [True, False, True]


def test_scalar_fast_path_matches_the_vectorised_kinematics(finger: FingerModel) -> None:
    @given(joints(finger))
    def check(th: np.ndarray) -> None:
        tip, jac = finger.tip_and_jacobian(th)
        np.testing.assert_allclose(tip, finger.fk(th), atol=1e-15)
        np.testing.assert_allclose(jac, finger.jacobian(th), atol=1e-15)

    check()


def test_refine_many_is_refine_row_by_row(finger: FingerModel) -> None:
    """Each row stops where the one-target Newton loop stops: converged rows early, the rest
    after the same number of steps (an unreachable target takes them all)."""
    seeds = np.radians([[5, 30, 40, 30], [0, 10, 10, 10], [-10, 60, 50, 20], [0, 0, 0, 0]])
    targets = np.array(
        [
            finger.fk(seeds[0])
            + np.array([0.004, -0.003, 0.002]),  # near: converges in a few steps
            finger.fk(np.radians([10, 70, 60, 40])),  # far from its seed
            [1.0, 0.0, 0.0],  # out of reach: never converges
            [0.05, 0.02, 0.06],  # from the stretched, singular posture
        ]
    )
    for steps, tol in ((8, 1e-7), (2, 1e-7), (8, 1e-3), (20, 1e-9)):
        kwargs = {} if (steps, tol) == (8, 1e-7) else {"steps": steps, "tol": tol}
        joints_, residuals = finger.refine_many(targets, seeds, **kwargs)  # type: ignore[arg-type]
        for row in range(len(targets)):
            one = finger.refine(targets[row], seeds[row], **kwargs)  # type: ignore[arg-type]
            # Round-off apart (the batch solves its 3 × 3 systems in another order): ~1e-8 rad
            # along the self-motion, where the posture does not move the tip. A row that does
            # not converge takes every step, each amplifying that round-off: under
            # OPENBLAS_CORETYPE=Sandybridge the unreachable row's tips were 6e-9 m apart.
            np.testing.assert_allclose(joints_[row], one.joints, rtol=0, atol=1e-6)
            near = 1e-9 if one.converged else 1e-7
            np.testing.assert_allclose(finger.fk(joints_[row]), finger.fk(one.joints), atol=near)
            assert residuals[row] == pytest.approx(one.residual, rel=1e-6, abs=1e-9)
    # The defaults are 8 steps to 1e-7: an unreachable row stops after exactly 8.
    far, _ = finger.refine_many(targets[2:3], seeds[2:3])
    eight, _ = finger.refine_many(targets[2:3], seeds[2:3], steps=8)
    seven, _ = finger.refine_many(targets[2:3], seeds[2:3], steps=7)
    np.testing.assert_array_equal(far, eight)
    assert not np.allclose(far, seven, rtol=0, atol=1e-4)
    one = finger.refine(targets[2], seeds[2])
    assert not one.converged
    np.testing.assert_allclose(one.joints, finger.refine(targets[2], seeds[2], steps=8).joints)
    assert not np.allclose(
        one.joints, finger.refine(targets[2], seeds[2], steps=9).joints, rtol=0, atol=1e-4
    )


def test_a_target_already_within_tolerance_takes_no_step(finger: FingerModel) -> None:
    """A seed whose tip is within ``tol`` of the target comes back untouched, bit for bit (a
    Newton step would move it by ~1e-9); one just outside is stepped."""
    seed = np.radians([5.0, 30.0, 40.0, 30.0])
    near = finger.fk(seed) + np.array([3e-8, -4e-8, 0.0])  # 5e-8 away
    res = finger.refine(near, seed)
    np.testing.assert_array_equal(res.joints, seed)
    assert res.residual == pytest.approx(5e-8, rel=1e-6)
    joints_, residuals = finger.refine_many(near[None], seed[None])
    np.testing.assert_array_equal(joints_[0], seed)
    assert residuals[0] == pytest.approx(5e-8, rel=1e-6)
    outside = finger.refine(finger.fk(seed) + np.array([3e-7, -4e-7, 0.0]), seed)  # 5e-7 away
    assert not np.array_equal(outside.joints, seed)
    assert outside.residual < 1e-10


def test_converged_means_within_a_micrometre_whatever_the_tolerance(finger: FingerModel) -> None:
    seed = np.radians([5.0, 30.0, 40.0, 30.0])
    tip = finger.fk(seed)
    for offset, converged in ((5e-7, True), (2e-6, False)):
        res = finger.refine(tip + np.array([offset, 0.0, 0.0]), seed, steps=0)
        assert res.residual == pytest.approx(offset, rel=1e-6)
        assert res.converged is converged
    # A coarser tolerance than 1e-6 is honoured as asked.
    assert finger.refine(tip + np.array([5e-6, 0.0, 0.0]), seed, steps=0, tol=1e-5).converged


def test_tolerances_are_strict_bounds(finger: FingerModel) -> None:
    """A residual equal to ``tol`` is not within it (refine and refine_many agree on it), and
    with no tolerance the joint ranges include their ends."""
    seed = np.radians([5.0, 30.0, 40.0, 30.0])
    goal = finger.fk(seed) + np.array([3e-5, -4e-5, 1e-5])
    exact = float(np.linalg.norm(goal - finger.tip_and_jacobian(seed)[0]))
    assert not np.array_equal(finger.refine(goal, seed, tol=exact).joints, seed)
    assert not finger.refine(goal, seed, steps=0, tol=exact).converged
    assert finger.refine(goal, seed, steps=0, tol=np.nextafter(exact, 1.0)).converged
    err = goal - finger.tip_and_jacobian_many(seed[None])[0]
    exact_many = float(np.sqrt(np.einsum("ni,ni->n", err, err))[0])
    joints_, _ = finger.refine_many(goal[None], seed[None], tol=exact_many)
    assert not np.array_equal(joints_[0], seed)
    lo, hi = finger.joint_min, finger.joint_max
    assert bool(finger.within_limits(lo, tol=0.0))
    assert bool(finger.within_limits(hi, tol=0.0))
    assert not bool(finger.within_limits(np.nextafter(hi, np.inf), tol=0.0))
    assert not bool(finger.within_limits(np.nextafter(lo, -np.inf), tol=0.0))
