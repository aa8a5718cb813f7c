from __future__ import annotations

import numpy as np
import pytest

from mansoc.domain.arm import Puma560
from mansoc.errors import UnreachableError

ARM = Puma560()


def test_known_pose_at_zero() -> None:
    # Corke's fkine(qz) is (0.4521, -0.1500, 0.4318) without the 0.6718 m base height.
    t = ARM.fk(np.zeros(6))
    np.testing.assert_allclose(t[:3, 3], [0.4521, -0.15005, 0.4318 + 0.6718], atol=1e-9)
    np.testing.assert_allclose(t[:3, :3], np.eye(3), atol=1e-12)


def test_known_pose_arm_up() -> None:
    # q2 = 90°: the upper arm (a2) and a3 point up, the forearm (d4) points back along −x.
    q = np.radians([0, 90, 0, 0, 0, 0])
    p = ARM.fk(q)[:3, 3]
    np.testing.assert_allclose(p[1], -0.15005, atol=1e-9)
    assert p[2] == pytest.approx(0.6718 + 0.4318 + 0.0203, abs=1e-9)
    assert p[0] == pytest.approx(-0.4318, abs=1e-9)


def test_ik_round_trip_over_random_reachable_poses() -> None:
    rng = np.random.default_rng(42)
    for _ in range(300):
        q = rng.uniform(ARM.qlim[:, 0], ARM.qlim[:, 1])
        t = ARM.fk(q)
        sol = ARM.ik(t, q_ref=q)
        np.testing.assert_allclose(ARM.fk(sol), t, atol=1e-8)
        np.testing.assert_allclose(sol, q, atol=1e-6)  # the nearest solution is the original
        assert ARM.within_limits(sol)


def test_all_solutions_reach_the_pose() -> None:
    q = np.radians([20, 30, -40, 15, 50, -30])
    t = ARM.fk(q)
    sols = ARM.ik_all(t, q)
    good = [s for s in sols if np.allclose(ARM.fk(s), t, atol=1e-8)]
    assert len(good) >= 2  # Corke's q2, q3, q4 limits keep two of the eight branches here
    assert len({tuple(np.round(s, 6)) for s in good}) == len(good)


def test_default_reference_is_within_limits() -> None:
    assert ARM.within_limits(ARM.q_ready)
    t = ARM.fk(ARM.q_ready)
    np.testing.assert_allclose(ARM.ik(t), ARM.q_ready, atol=1e-8)


def test_wrist_singularity_is_solved() -> None:
    """At q5 = 0 only q4 + q6 is determined: q4 stays at its reference and q6 makes up the
    sum, so the posture the pose came from is found again, joint for joint."""
    q = np.radians([10, 20, -30, 40, 0, 25])
    t = ARM.fk(q)
    sol = ARM.ik(t, q)
    np.testing.assert_allclose(sol, q, atol=1e-8)
    np.testing.assert_allclose(ARM.fk(sol), t, atol=1e-8)


@pytest.mark.parametrize("q4_ref_deg", [-60.0, -20.0, 0.0, 75.0])
def test_the_singular_wrist_keeps_q4_at_its_reference_and_q6_makes_up_the_sum(
    q4_ref_deg: float,
) -> None:
    q = np.radians([10, 20, -30, 40, 0, 25])
    ref = q.copy()
    ref[3] = np.radians(q4_ref_deg)
    sol = ARM.ik(ARM.fk(q), ref)
    assert sol[3] == pytest.approx(np.radians(q4_ref_deg), abs=1e-9)
    assert sol[4] == pytest.approx(0.0, abs=1e-9)
    assert sol[3] + sol[5] == pytest.approx(np.radians(65.0), abs=1e-9)  # q4 + q6, as posed
    np.testing.assert_allclose(sol[:3], q[:3], atol=1e-8)


@pytest.mark.parametrize("position", [(3.0, 0.0, 0.5), (0.0, 0.0, 3.0), (0.01, 0.0, 0.6718)])
def test_unreachable_raises_clear_error(position: tuple[float, float, float]) -> None:
    t = np.eye(4)
    t[:3, 3] = position
    with pytest.raises(UnreachableError, match="reach"):
        ARM.ik(t)


def test_non_finite_target_is_unreachable() -> None:
    t = np.eye(4)
    t[0, 3] = np.nan
    with pytest.raises(UnreachableError, match="finite"):
        ARM.ik(t)


def test_known_pose_from_the_issue_is_solved() -> None:
    """A pose the IK once refused (q2 beyond 110°, inside Corke's −45…225°)."""
    q = np.radians([-58.1, 139.7, -27.0, -43.9, 59.4, 75.5])
    np.testing.assert_allclose(ARM.ik(ARM.fk(q), q), q, atol=1e-8)


@pytest.mark.slow
def test_ik_is_complete_inside_the_limits() -> None:
    """10,000 random postures inside the limits, a quarter of them with q4 or q6 within 3° of a
    limit (q6 spans more than a turn): every pose is solved, and the batched reach margins agree
    that each keeps at least its own posture's margin."""
    rng = np.random.default_rng(7)
    lo, hi = ARM.qlim[:, 0], ARM.qlim[:, 1]
    qs = rng.uniform(lo, hi, (10_000, 6))
    edge = rng.random(10_000) < 0.25
    for j in (3, 5):
        near = rng.uniform(0, np.radians(3), 10_000)
        qs[edge, j] = np.where(rng.random(edge.sum()) < 0.5, lo[j] + near[edge], hi[j] - near[edge])
    poses = np.array([ARM.fk(q) for q in qs])
    for q, t in zip(qs, poses, strict=True):
        sol = ARM.ik(t, q_ref=q)
        np.testing.assert_allclose(ARM.fk(sol), t, atol=1e-8)
        assert ARM.within_limits(sol)
    margins = ARM.reach_margins(poses[:, :3, :3], poses[:, :3, 3])
    own = np.array([ARM.joint_margin(q) for q in qs])
    assert np.all(margins >= own - 1e-9)
    # The vectorised numpy definition and the compiled scalar loop give the same margins.
    from mansoc.domain import kernels

    if kernels.enabled():
        with kernels.using(False):
            reference = ARM.reach_margins(poses[:, :3, :3], poses[:, :3, 3])
        np.testing.assert_allclose(margins, reference, rtol=0, atol=1e-12)


@pytest.mark.parametrize("beyond", [1.001, 1.05, 1.3])
def test_a_wrist_centre_beyond_the_elbows_stretch_has_no_solution(beyond: float) -> None:
    """The wrist centre at ``beyond`` times the arm's full planar stretch ``a2 + √(a3² + d4²)``
    from the shoulder: no joint solution at all (a clipped elbow would reach only the sphere)."""
    d1, d3 = float(ARM.d[0]), float(ARM.d[2])
    stretch = float(ARM.a[1]) + float(np.hypot(ARM.a[2], ARM.d[3]))
    u = beyond * stretch
    t = np.eye(4)
    t[:3, 3] = (np.sqrt(u * u + d3 * d3), 0.0, d1)
    assert ARM.ik_all(t) == []
    inside = t.copy()
    inside[0, 3] = np.sqrt((0.98 * stretch) ** 2 + d3 * d3)
    assert all(np.allclose(ARM.fk(q)[:3, 3], inside[:3, 3], atol=1e-8) for q in ARM.ik_all(inside))
