from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mansoc.domain import kernels
from mansoc.domain.arm import ArmBound, Puma560
from mansoc.domain.geometry import Transform
from mansoc.errors import UnreachableError

ARM = Puma560()


def _variant(
    d3: float | None = None, a2: float | None = None, **ranges_deg: tuple[float, float]
) -> Puma560:
    """The PUMA with another shoulder offset ``d3``, upper arm ``a2`` (m) or joint ranges
    (``q3=(-270, 270)``: degrees)."""
    d, a, qlim = ARM.d.copy(), ARM.a.copy(), ARM.qlim.copy()
    if d3 is not None:
        d[2] = d3
    if a2 is not None:
        a[1] = a2
    for name, span in ranges_deg.items():
        qlim[int(name[1:]) - 1] = np.radians(span)
    return Puma560(d=d, a=a, qlim=qlim)


_LONG = _variant(a2=0.6, q3=(-270.0, 270.0))
"""An upper arm of 0.6 m, so that the folded wrist centre is off the shoulder, and q3 widened
so that the elbow both stretches straight and folds back."""


def _off_the_wrist_singularity(qs: np.ndarray) -> np.ndarray:
    """Postures ``(..., 6)`` with |q5| at least 0.05 rad (in place)."""
    qs[..., 4] = np.copysign(np.maximum(np.abs(qs[..., 4]), 0.05), qs[..., 4])
    return qs


def test_known_pose_at_zero() -> None:
    # Corke's fkine(qz) is (0.4521, -0.1500, 0.4318) without the 0.6718 m base height.
    t = ARM.fk(np.zeros(6))
    np.testing.assert_allclose(t[:3, 3], [0.4521, -0.15005, 0.4318 + 0.6718], atol=1e-9)
    np.testing.assert_allclose(t[:3, :3], np.eye(3), atol=1e-12)


def test_the_joint_limits_are_corkes() -> None:
    """The module's documented limits, degrees: q1 ±160, q2 −45…225, q3 −225…45, q4 −110…170,
    q5 ±100, q6 ±266 — and a model is immutable, compared by identity."""
    np.testing.assert_array_equal(
        np.round(np.degrees(ARM.qlim), 9),
        [[-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100], [-266, 266]],
    )
    with pytest.raises(dataclasses.FrozenInstanceError):
        ARM.d = np.zeros(6)  # type: ignore[misc]
    assert Puma560() != Puma560()
    assert len({ARM, Puma560()}) == 2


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
    assert all(ARM.within_limits(s, tol=0.0) for s in sols)  # the default margin is 0
    good = [s for s in sols if np.allclose(ARM.fk(s), t, atol=1e-8)]
    assert len(good) >= 2  # Corke's q2, q3, q4 limits keep two of the eight branches here
    assert len({tuple(np.round(s, 6)) for s in good}) == len(good)


def test_the_ready_posture_is_the_documented_one() -> None:
    """docs/conventions.md: the default IK reference is (0, 45°, −45°, 0, 45°, 0)."""
    np.testing.assert_allclose(np.degrees(ARM.q_ready), [0, 45, -45, 0, 45, 0], atol=1e-12)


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


def test_the_flipped_singular_wrist_keeps_q4_and_q6_makes_up_the_difference() -> None:
    """q5 = −180° (outside the PUMA's ±100°, so an arm with a wider wrist): R36 = Rz(q4) Ry(π)
    Rz(q6) fixes only q4 − q6; q4 stays at its reference, q5 is −π and q6 makes up the
    difference, the pose found again."""
    wide = _variant(q5=(-190.0, 190.0))
    for q6_deg in (25.0, 70.0):  # q4 − q6 of either sign
        q = np.radians([10.0, 20.0, -30.0, 40.0, -180.0, q6_deg])
        t = wide.fk(q)
        for q4_ref_deg in (40.0, -15.0, 70.0):
            ref = q.copy()
            ref[3] = np.radians(q4_ref_deg)
            sol = wide.ik(t, ref)
            np.testing.assert_allclose(wide.fk(sol), t, atol=1e-8)
            assert sol[3] == pytest.approx(ref[3], abs=1e-9)
            assert sol[4] == pytest.approx(-np.pi, abs=1e-9)
            # q4 − q6 as posed, to a turn
            assert np.cos(sol[3] - sol[5] - (q[3] - q[5])) == pytest.approx(1.0, abs=1e-12)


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


def test_the_unreachable_error_names_the_position_in_metres() -> None:
    t = np.eye(4)
    t[:3, 3] = (3.123456, -0.000049, 0.5)
    with pytest.raises(UnreachableError) as caught:
        ARM.ik(t)
    assert str(caught.value) == (
        "pose is outside the PUMA 560's reach or joint limits (position [3.1235, -0.0, 0.5] m)"
    )
    for bad in (np.eye(3), np.eye(4)[:3], np.eye(5)):
        with pytest.raises(UnreachableError, match="finite 4x4"):
            ARM.ik(bad)


def test_non_finite_target_is_unreachable() -> None:
    t = np.eye(4)
    t[0, 3] = np.nan
    with pytest.raises(UnreachableError, match="finite"):
        ARM.ik(t)


def test_known_pose_from_the_issue_is_solved() -> None:
    """A pose the IK once refused (q2 beyond 110°, inside Corke's −45…225°)."""
    q = np.radians([-58.1, 139.7, -27.0, -43.9, 59.4, 75.5])
    np.testing.assert_allclose(ARM.ik(ARM.fk(q), q), q, atol=1e-8)


def test_a_wrist_centre_inside_the_shoulder_offset_has_no_solution() -> None:
    """The wrist centre nearer the first axis than the shoulder offset d3 (0.15 m): no arm
    posture puts it there, and ik_all says so rather than returning postures that miss."""
    for rho in (0.0, 0.05, 0.149):
        t = np.eye(4)
        t[:3, 3] = (rho, 0.0, 0.9)
        assert ARM.ik_all(t) == []
        assert ARM.ik_all(t, margin=-10.0) == []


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


def _reference_margin(t: np.ndarray, arm: Puma560 = ARM) -> float:
    """The reach margin of pose ``t`` by brute force: every branch :meth:`Puma560.ik_all` finds
    with the limits ignored, each joint tried at seven 2π shifts for its best place in its range
    (a joint no shift fits scores its smallest gap, negative)."""
    lo, hi = arm.qlim[:, 0], arm.qlim[:, 1]
    best = -np.inf
    shifts = 2 * np.pi * np.arange(-3, 4)
    for sol in arm.ik_all(t, margin=-100.0):
        if not np.allclose(arm.fk(sol), t, atol=1e-8):
            continue
        x = sol[:, None] + shifts[None, :]
        per_joint = np.max(np.minimum(x - lo[:, None], hi[:, None] - x), axis=1)
        best = max(best, float(per_joint.min()))
    return best


def _poses(rng: np.random.Generator, n: int, widen_deg: float) -> np.ndarray:
    """``n`` flange poses fk(q), q drawn across the limits widened by ``widen_deg`` (so some
    poses keep no margin), the wrist kept off its singularity (|q5| ≥ 3°)."""
    lo, hi = ARM.qlim[:, 0] - np.radians(widen_deg), ARM.qlim[:, 1] + np.radians(widen_deg)
    qs = rng.uniform(lo, hi, (n, 6))
    q5 = qs[:, 4]
    qs[:, 4] = np.where(np.abs(q5) < np.radians(3), np.copysign(np.radians(3), q5) + q5, q5)
    return np.array([ARM.fk(q) for q in qs])


@pytest.mark.parametrize("compiled", [False, True])
def test_reach_margins_are_the_best_branchs_wrapped_margin(compiled: bool) -> None:
    """Against the brute force of :func:`_reference_margin`, on both paths: poses from postures
    inside and up to 40° outside the limits, two out of reach and one on the base's axis
    (closer to it than the shoulder offset d3): ``-inf`` for the last three."""
    poses = list(_poses(np.random.default_rng(11), 150, widen_deg=40.0))
    for position in ((1.5, 0.0, 0.6718), (0.0, 0.3, 2.0), (0.05, 0.0, 0.9)):
        far = np.eye(4)
        far[:3, 3] = position
        poses.append(far)
    stack = np.array(poses)
    with kernels.using(compiled):
        margins = ARM.reach_margins(stack[:, :3, :3], stack[:, :3, 3])
    reference = np.array([_reference_margin(t) for t in stack])
    assert np.all(np.isneginf(margins[-3:]))
    assert np.all(np.isneginf(reference[-3:]))
    np.testing.assert_allclose(margins[:-3], reference[:-3], rtol=0, atol=1e-9)
    assert np.sum(margins < 0) >= 5
    assert np.sum(margins > np.radians(20)) >= 20


def test_the_compiled_reach_margins_are_the_numpy_definition() -> None:
    """The scalar loop and the vectorised definition, pose for pose, on postures near every
    limit (each joint within 3° of one end, q6 spanning more than a turn)."""
    rng = np.random.default_rng(5)
    lo, hi = ARM.qlim[:, 0], ARM.qlim[:, 1]
    qs = rng.uniform(lo, hi, (300, 6))
    for j in range(6):
        rows = slice(j * 50, (j + 1) * 50)
        near = rng.uniform(0, np.radians(3), 50)
        qs[rows, j] = np.where(rng.random(50) < 0.5, lo[j] + near, hi[j] - near)
    poses = np.array([ARM.fk(q) for q in qs])
    with kernels.using(True):
        compiled = ARM.reach_margins(poses[:, :3, :3], poses[:, :3, 3])
    with kernels.using(False):
        reference = ARM.reach_margins(poses[:, :3, :3], poses[:, :3, 3])
    np.testing.assert_allclose(compiled, reference, rtol=0, atol=1e-12)
    own = np.array([ARM.joint_margin(q) for q in qs])
    assert np.all(compiled >= own - 1e-9)


def test_joint_margin_is_the_gap_to_the_nearest_limit() -> None:
    # q_ready = (0, 45, -45, 0, 45, 0)°: q5 is 55° from its +100° limit, the closest of all.
    assert ARM.joint_margin(ARM.q_ready) == pytest.approx(np.radians(55.0), abs=1e-12)
    q = ARM.q_ready.copy()
    q[1] = np.radians(-50.0)  # 5° below q2's −45°
    assert ARM.joint_margin(q) == pytest.approx(np.radians(-5.0), abs=1e-12)
    q = ARM.q_ready.copy()
    q[2] = np.radians(40.0)  # 5° below q3's +45°
    assert ARM.joint_margin(q) == pytest.approx(np.radians(5.0), abs=1e-12)


def test_within_limits_at_its_ends() -> None:
    lo, hi = ARM.qlim[:, 0], ARM.qlim[:, 1]
    assert ARM.within_limits(lo)
    assert ARM.within_limits(hi)
    assert ARM.within_limits(lo, tol=0.0)
    assert ARM.within_limits(hi, tol=0.0)
    assert ARM.within_limits(hi + 0.5e-9)
    assert not ARM.within_limits(hi + 2e-9)
    assert not ARM.within_limits(lo - 2e-9)
    assert ARM.within_limits(hi + 0.1, tol=0.2)
    assert not ARM.within_limits(hi, tol=-1e-3)
    for j in range(6):
        q = ARM.q_ready.copy()
        q[j] = hi[j] + 0.01
        assert not ARM.within_limits(q)
        q[j] = lo[j] - 0.01
        assert not ARM.within_limits(q)


def test_solve_keeps_the_margin_or_finds_nothing() -> None:
    """``solve`` keeps ``margin`` from every limit: at the ready pose a 50° margin finds the
    ready posture itself (its own margin is 55°), and more than the best branch keeps finds
    nothing."""
    t = ARM.fk(ARM.q_ready)
    best = float(ARM.reach_margins(t[None, :3, :3], t[None, :3, 3])[0])
    q = ARM.solve(t, margin=np.radians(50.0))
    assert q is not None
    np.testing.assert_allclose(q, ARM.q_ready, atol=1e-9)
    near = ARM.solve(t, margin=best - 1e-6)
    assert near is not None
    assert ARM.joint_margin(near) >= best - 1e-6 - 1e-9
    np.testing.assert_allclose(ARM.fk(near), t, atol=1e-8)
    assert ARM.solve(t, margin=best + 1e-6) is None


_START = Transform.from_xyz_rpy((0.02, 0.05, -0.1), (0.1, 0.4, -0.7))
"""The hand frame the bounds of these tests put at the arm's ready posture."""


def _bound(margin_deg: float = 2.0) -> ArmBound:
    hand_on_flange = Transform.from_xyz_rpy((0.01, -0.02, 0.12), (0.3, -0.2, 0.5))
    return ArmBound.at_ready(ARM, _START, hand_on_flange, np.radians(margin_deg))


def test_the_bound_puts_the_ready_flange_at_the_start_frame() -> None:
    """``at_ready``: the flange pose of the start frame is fk(q_ready), and the flange pose of
    any hand frame is ``T_W_O · T_O_H · T_6_H⁻¹`` written out in matrices."""
    bound = _bound()
    np.testing.assert_allclose(bound.flange_pose(_START).matrix, ARM.fk(ARM.q_ready), atol=1e-12)
    hand = Transform.from_xyz_rpy((-0.03, 0.01, 0.08), (0.0, -0.3, 0.2))
    expected = (
        bound.object_in_world.matrix @ hand.matrix @ np.linalg.inv(bound.hand_on_flange.matrix)
    )
    np.testing.assert_allclose(bound.flange_pose(hand).matrix, expected, atol=1e-12)


def test_the_bounds_margins_are_the_arms_at_the_flange_poses() -> None:
    """Batched hand frames: each margin is the arm's at that frame's flange pose; ``margin_of``,
    ``reachable`` and ``reaches`` agree with it, the threshold exact."""
    bound = _bound()
    rng = np.random.default_rng(3)
    frames = [
        Transform.from_xyz_rpy(rng.uniform(-0.3, 0.3, 3), rng.uniform(-1.5, 1.5, 3))
        for _ in range(40)
    ]
    frames.append(Transform.from_xyz_rpy((3.0, 0.0, 0.0)))  # far out of reach
    rot = np.array([f.rotation for f in frames])
    org = np.array([f.translation for f in frames])
    margins = bound.margins(rot, org)
    flanges = np.array([bound.flange_pose(f).matrix for f in frames])
    np.testing.assert_allclose(
        margins, ARM.reach_margins(flanges[:, :3, :3], flanges[:, :3, 3]), rtol=0, atol=1e-12
    )
    assert np.isneginf(margins[-1])
    assert np.sum(margins >= bound.margin) >= 5
    assert np.sum(margins < bound.margin) >= 5
    for f, m in zip(frames, margins, strict=True):
        assert bound.margin_of(f) == pytest.approx(m, abs=1e-12) or np.isneginf(m)
        assert bound.reaches(f) == (m >= bound.margin)
    np.testing.assert_array_equal(bound.reachable(rot, org), margins >= bound.margin)
    # The threshold is the margin itself: a bound asking exactly a frame's margin reaches it.
    own = bound.margin_of(_START)
    assert own >= np.radians(55.0) - 1e-12  # the ready posture's own margin
    exact = dataclasses.replace(bound, margin=own)
    assert exact.reaches(_START)
    assert not dataclasses.replace(bound, margin=own + 1e-9).reaches(_START)


def test_the_bounds_joints_keep_its_margin() -> None:
    bound = _bound(margin_deg=10.0)
    q = bound.joints(_START, ARM.q_ready)
    assert q is not None
    np.testing.assert_allclose(q, ARM.q_ready, atol=1e-9)
    hand = Transform.from_xyz_rpy((0.0, 0.02, -0.05), (0.05, 0.2, -0.5))  # its margin: 26.9°
    q = bound.joints(hand)
    assert q is not None
    assert ARM.joint_margin(q) >= bound.margin - 1e-9
    np.testing.assert_allclose(ARM.fk(q), bound.flange_pose(hand).matrix, atol=1e-8)
    greedy = dataclasses.replace(bound, margin=bound.margin_of(hand) + 1e-6)
    assert greedy.joints(hand) is None
    assert bound.joints(Transform.from_xyz_rpy((3.0, 0.0, 0.0))) is None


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
    if kernels.enabled():
        with kernels.using(False):
            reference = ARM.reach_margins(poses[:, :3, :3], poses[:, :3, 3])
        np.testing.assert_allclose(margins, reference, rtol=0, atol=1e-12)


@pytest.mark.parametrize("d3", [0.0, -0.15005])
def test_an_arm_without_or_with_a_mirrored_shoulder_offset_is_solved(d3: float) -> None:
    """The IK holds for other DH parameters than the PUMA's: no shoulder offset (d3 = 0), and
    one on the other side (d3 < 0) — 100 random postures inside the limits found again."""
    arm = _variant(d3=d3)
    rng = np.random.default_rng(9)
    lo, hi = arm.qlim[:, 0], arm.qlim[:, 1]
    for q in rng.uniform(lo + 0.05, hi - 0.05, (100, 6)):
        _off_the_wrist_singularity(q)
        sol = arm.ik(arm.fk(q), q)
        np.testing.assert_allclose(sol, q, atol=1e-7)


def test_solve_wraps_each_joint_to_the_fitting_turn_nearest_any_reference() -> None:
    """Against a brute force over every turn: for random postures and references anywhere
    (inside the limits, or up to three turns outside them), each joint of the solution is the
    2π shift of its value that fits the limits nearest the reference, and the solution is no
    farther from the reference than the posture the pose came from."""
    rng = np.random.default_rng(11)
    lo, hi = ARM.qlim[:, 0], ARM.qlim[:, 1]
    turns = 2 * np.pi * np.arange(-8, 9)
    for n in range(300):
        q = rng.uniform(lo, hi)
        _off_the_wrist_singularity(q)
        spread = 0.0 if n < 100 else 3 * 2 * np.pi
        ref = rng.uniform(lo - spread, hi + spread)
        sol = ARM.solve(ARM.fk(q), ref)
        assert sol is not None
        assert ARM.within_limits(sol)
        np.testing.assert_allclose(ARM.fk(sol), ARM.fk(q), atol=1e-8)
        assert np.sum((sol - ref) ** 2) <= np.sum((q - ref) ** 2) + 1e-9
        for j in range(6):
            shifts = sol[j] + turns
            fits = shifts[(shifts >= lo[j] - 1e-9) & (shifts <= hi[j] + 1e-9)]
            assert abs(sol[j] - ref[j]) <= np.min(np.abs(fits - ref[j])) + 1e-12


def test_postures_on_their_limits_are_found_again() -> None:
    """Joints exactly at a limit (q5 at ±100°, where the flipped wrist cannot stand in, and the
    others at either end): ik_all finds the posture itself, to round-off."""
    rng = np.random.default_rng(12)
    lo, hi = ARM.qlim[:, 0], ARM.qlim[:, 1]
    for n in range(24):
        q = rng.uniform(lo + 0.1, hi - 0.1)
        q[3] = np.radians(rng.uniform(0.0, 60.0))  # its flip q4 ± 180° is out of range
        q[4] = hi[4] if n % 2 else lo[4]
        j = (0, 1, 2, 5)[n % 4]
        q[j] = hi[j] if n % 3 else lo[j]
        sols = ARM.ik_all(ARM.fk(q), q)
        assert any(np.allclose(s, q, atol=1e-7) for s in sols), np.degrees(q)


def test_the_shoulder_singularity_keeps_q1_at_its_reference() -> None:
    """No shoulder offset and the wrist centre on the base axis: q1 is free; the shoulder's two
    branches take it at its reference and half a turn from it, every solution reaches the pose,
    and the nearest keeps q1 at the reference."""
    arm = _variant(d3=0.0)
    t = arm.fk(arm.q_ready)
    t[:3, 3] = (0.0, 0.0, 0.6718 + 0.5)
    for q1_ref_deg in (-50.0, 0.0, 35.0, 120.0):
        ref = arm.q_ready.copy()
        ref[0] = np.radians(q1_ref_deg)
        sols = arm.ik_all(t, ref)
        assert sols
        for s in sols:
            assert np.cos(2 * (s[0] - ref[0])) == pytest.approx(1.0, abs=1e-12)
            np.testing.assert_allclose(arm.fk(s), t, atol=1e-8)
        nearest = arm.solve(t, ref)
        assert nearest is not None
        assert nearest[0] == pytest.approx(ref[0], abs=1e-12)


@pytest.mark.parametrize("d3", [0.15005, -0.15005])
@pytest.mark.parametrize("inside", [0.0, 5e-13])
def test_a_wrist_centre_on_the_shoulder_offsets_cylinder_is_solved(
    d3: float, inside: float
) -> None:
    """The wrist centre at the distance |d3| from the base axis (or within the 1e-12 m slack
    inside it): the shoulder's two branches meet, and the pose is solved."""
    arm = _variant(d3=d3)
    t = arm.fk(arm.q_ready)
    t[:3, 3] = (abs(d3) - inside, 0.0, 0.6718 + 0.7)
    sol = arm.solve(t)
    assert sol is not None
    np.testing.assert_allclose(arm.fk(sol), t, atol=1e-8)


@pytest.mark.parametrize("psi_deg", [0.0, 180.0])
def test_the_straight_and_the_folded_elbow_are_solved(psi_deg: float) -> None:
    """The elbow at the ends of its range, stretched straight and folded back (q3 limits
    widened so that both fit, and an upper arm of 0.6 m so that the folded wrist centre is off
    the shoulder): where round-off puts the elbow's cosine just past ±1 the pose is still
    solved."""
    arm = _LONG
    beta = np.arctan2(float(arm.d[3]), float(arm.a[2]))
    rng = np.random.default_rng(13)
    lo, hi = arm.qlim[:, 0], arm.qlim[:, 1]
    for q in rng.uniform(lo + 0.1, hi - 0.1, (60, 6)):
        q[2] = np.radians(psi_deg) - beta
        _off_the_wrist_singularity(q)
        t = arm.fk(q)
        sol = arm.solve(t, q)
        assert sol is not None, np.degrees(q)
        np.testing.assert_allclose(arm.fk(sol), t, atol=1e-7)


@pytest.mark.parametrize("total_deg", [-150.0, -30.0, 40.0, 160.0])
def test_a_singular_wrist_off_by_round_off_is_solved_on_its_branch(total_deg: float) -> None:
    """R36 as round-off leaves it at the wrist's singularity, its (2, 2) entry one ulp inside
    ±1: q5 is 0 or −π as the sign says, q4 keeps its reference, and Rz(q4) Ry(−q5) Rz(q6) is
    R36 again (q6 makes up the sum or the difference, of either sign)."""
    from scipy.spatial.transform import Rotation

    total = np.radians(total_deg)
    c, s = np.cos(total), np.sin(total)
    q4_ref = np.radians(25.0)
    for flipped in (False, True):
        z = -1.0 if flipped else 1.0
        r36 = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([z, 1.0, z])
        r36[2, 2] = np.nextafter(z, 0.0)
        ((q4, q5, q6),) = ARM._wrist_solutions(r36, q4_ref)
        assert q4 == q4_ref
        assert q5 == (-np.pi if flipped else 0.0)
        rebuilt = Rotation.from_euler("ZYZ", [q4, -q5, q6]).as_matrix()
        np.testing.assert_allclose(rebuilt, r36, atol=1e-12)


def _edge_poses() -> list[tuple[Puma560, np.ndarray]]:
    """Poses at the edges of the IK's cases, each with its arm: the wrist centre on the
    shoulder offset's cylinder (or 5e-13 m inside it) for either sign of d3, random postures
    of the mirrored arm, the elbow stretched straight and folded back (an upper arm of 0.6 m,
    q3 widened), and wrist centres a little beyond the stretch."""
    out: list[tuple[Puma560, np.ndarray]] = []
    rng = np.random.default_rng(14)
    for d3 in (0.15005, -0.15005):
        arm = _variant(d3=d3)
        for inside in (0.0, 5e-13):
            t = arm.fk(arm.q_ready)
            t[:3, 3] = (abs(d3) - inside, 0.0, 0.6718 + 0.7)
            out.append((arm, t))
    mirrored = _variant(d3=-0.15005)
    for q in rng.uniform(mirrored.qlim[:, 0], mirrored.qlim[:, 1], (20, 6)):
        _off_the_wrist_singularity(q)
        out.append((mirrored, mirrored.fk(q)))
    long = _LONG
    beta = np.arctan2(float(long.d[3]), float(long.a[2]))
    for psi in (0.0, np.pi):
        for q in rng.uniform(long.qlim[:, 0] + 0.1, long.qlim[:, 1] - 0.1, (20, 6)):
            q[2] = psi - beta
            _off_the_wrist_singularity(q)
            out.append((long, long.fk(q)))
    axial = _variant(d3=0.0)
    t = axial.fk(axial.q_ready)
    t[:3, 3] = (0.0, 0.0, 0.6718 + 0.5)  # the shoulder singularity: ρ = d3 = 0
    out.append((axial, t))
    limits = np.array([[-5.0, 5.0]] * 5 + [[-1.2, 0.8]])  # q6 binds on every branch, lopsided
    narrow = Puma560(qlim=limits)
    for q in rng.uniform(-np.pi, np.pi, (20, 6)):
        _off_the_wrist_singularity(q)
        out.append((narrow, narrow.fk(q)))
    lopsided = _variant(q5=(-100.0, 60.0))  # a wrist whose flip is not its mirror
    for q in rng.uniform(lopsided.qlim[:, 0], lopsided.qlim[:, 1], (20, 6)):
        _off_the_wrist_singularity(q)
        out.append((lopsided, lopsided.fk(q)))
    for beyond in (1.001, 1.3):
        t = ARM.fk(
            np.radians([20.0, 30.0, -float(np.degrees(np.arctan2(0.4318, 0.0203))), 0, 30, 0])
        )
        centre = t[:3, 3] - np.array([0.0, 0.0, 0.6718])
        t[:3, 3] = centre * beyond + np.array([0.0, 0.0, 0.6718])
        out.append((ARM, t))
    return out


@pytest.mark.parametrize("compiled", [False, True])
def test_reach_margins_at_the_edges_of_reach_are_the_brute_forces(compiled: bool) -> None:
    """:meth:`Puma560.reach_margins` on both paths at the poses of :func:`_edge_poses`:
    each the brute force's margin (``-inf`` beyond the stretch)."""
    cases = _edge_poses()
    for arm, t in cases:
        with kernels.using(compiled):
            margin = float(arm.reach_margins(t[None, :3, :3], t[None, :3, 3])[0])
        reference = _reference_margin(t, arm)
        if np.isneginf(reference):
            assert np.isneginf(margin)
        else:
            assert margin == pytest.approx(reference, abs=1e-9)
    assert sum(np.isneginf(_reference_margin(t, arm)) for arm, t in cases) == 2


def test_a_joint_on_its_limit_keeps_a_margin_of_zero() -> None:
    """Both margin definitions, numpy's wrapped margin and the scalar loop's, at each limit
    exactly, a little inside and a little outside, against the best of seven 2π shifts (0 at a
    limit, negative outside; q6's range spans more than a turn, so a shift can do better)."""
    from mansoc.domain.arm import _joint_margin

    shifts = 2 * np.pi * np.arange(-3, 4)
    for j in range(6):
        lo, hi = ARM.qlim[j]
        q = np.array([lo, hi, lo + 0.01, hi - 0.01, hi + 0.01])
        x = q[:, None] + shifts[None, :]
        expected = np.max(np.minimum(x - lo, hi - x), axis=1)
        if j != 5:
            np.testing.assert_allclose(expected, [0.0, 0.0, 0.01, 0.01, -0.01], atol=1e-12)
        np.testing.assert_allclose(ARM._wrapped_margin(j, q), expected, atol=1e-12)
        for value, want in zip(q, expected, strict=True):
            joints = ARM.q_ready.copy()
            joints[j] = value
            limits = np.array(ARM.qlim)
            limits[np.arange(6) != j] = [[-10.0, 10.0]]  # only joint j near a limit
            assert _joint_margin(joints, limits, 2 * np.pi) == pytest.approx(want, abs=1e-12)
    # Ranges that start below −2π (q6 from −380° to 300°, more than a turn: the second shift is
    # the first plus a turn; and from −400° to −300°, less than one: the gap outside it).
    rng = np.random.default_rng(15)
    for range_deg in ((-380.0, 300.0), (-400.0, -300.0)):
        odd = _variant(q6=range_deg)
        lo, hi = odd.qlim[5]
        q = rng.uniform(-3 * np.pi, 3 * np.pi, 200)
        x = q[:, None] + shifts[None, :]
        expected = np.max(np.minimum(x - lo, hi - x), axis=1)
        np.testing.assert_allclose(odd._wrapped_margin(5, q), expected, atol=1e-12)
        only = np.array(odd.qlim)
        only[:5] = [[-10.0, 10.0]]
        for value, want in zip(q, expected, strict=True):
            joints = odd.q_ready.copy()
            joints[5] = value
            assert _joint_margin(joints, only, 2 * np.pi) == pytest.approx(want, abs=1e-12)
