from __future__ import annotations

import dataclasses
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mansoc.domain.finger import FingerModel
from mansoc.domain.workspace import (
    DEFAULT_BIN,
    FingerSolution,
    WorkspaceModel,
    build_workspace,
    workspace_key,
)
from mansoc.domain.workspace_cache import cache_path, load_or_build


def test_grid_uses_the_papers_quarter_inch_bin(workspace: WorkspaceModel) -> None:
    assert workspace.bin_size == pytest.approx(0.25 * 0.0254)
    assert 0.05 < workspace.reachable_fraction < 0.5


def test_stored_solutions_place_the_fingertip_at_bin_centres(
    workspace: WorkspaceModel, finger: FingerModel
) -> None:
    reach = workspace.index > 0
    centres = workspace.bin_centers()[reach]
    joints = workspace.joints[reach]
    np.testing.assert_allclose(finger.fk(joints), centres, atol=1e-9)
    assert bool(np.all(finger.within_limits(joints)))
    np.testing.assert_allclose(finger.weighted_index(joints), workspace.index[reach], atol=1e-15)
    assert bool(np.all(np.isnan(workspace.joints[~reach])))


def test_stored_solution_is_the_best_on_the_self_motion(
    workspace: WorkspaceModel, finger: FingerModel
) -> None:
    """Brute force: many random IK solutions per bin never beat the stored one (beyond 0.5%)."""
    rng = np.random.default_rng(7)
    reach = np.argwhere(workspace.index > 0)
    centres = workspace.bin_centers()
    for i, j, k in reach[rng.choice(len(reach), 6, replace=False)]:
        best = 0.0
        for _ in range(150):
            res = finger.refine(
                centres[i, j, k], rng.uniform(finger.joint_min, finger.joint_max), steps=40
            )
            if res.converged:
                best = max(best, float(finger.weighted_index(res.joints)))
        assert workspace.index[i, j, k] >= best * 0.995


def _dense_best(finger: FingerModel, p: np.ndarray, n: int = 20001) -> float:
    """The best weighted index at fingertip position ``p`` over a dense scan of the self-motion:
    the distal link's absolute angle at ``n`` values over a turn, both abduction branches and
    both elbows, each posture solved in closed form here and kept only when the finger's own fk
    puts the tip at ``p`` within its limits."""
    l1, l2, l3 = (float(x) for x in finger.links)
    phi3 = np.linspace(-np.pi, np.pi, n)
    best = 0.0
    for side in (1.0, -1.0):
        rho = side * np.hypot(p[0], p[1]) - finger.abduction_offset
        wx, wy = rho - l3 * np.cos(phi3), p[2] - l3 * np.sin(phi3)
        c2 = (wx**2 + wy**2 - l1**2 - l2**2) / (2 * l1 * l2)
        inside = np.abs(c2) <= 1.0
        for elbow in (1.0, -1.0):
            q2 = elbow * np.arccos(c2[inside])
            q1 = np.arctan2(wy[inside], wx[inside]) - np.arctan2(
                l2 * np.sin(q2), l1 + l2 * np.cos(q2)
            )
            q0 = np.full(q1.shape, np.arctan2(side * p[1], side * p[0]))
            q = np.stack([q0, q1, q2, phi3[inside] - q1 - q2], axis=-1)
            q = (q + np.pi) % (2 * np.pi) - np.pi
            q = q[np.all((q >= finger.joint_min) & (q <= finger.joint_max), axis=1)]
            q = q[np.linalg.norm(finger.fk(q) - p, axis=1) < 1e-9]
            if len(q):
                best = max(best, float(finger.weighted_index(q).max()))
    return best


def test_stored_solution_is_never_beaten_by_a_dense_scan_of_the_self_motion(
    workspace: WorkspaceModel, finger: FingerModel
) -> None:
    """At 40 reachable bins: 20,001 samples of the self-motion per branch never find a better
    posture than the stored one (the model samples 180 and refines between the best two)."""
    rng = np.random.default_rng(2)
    reach = np.argwhere(workspace.index > 0)
    centres = workspace.bin_centers()
    for i, j, k in reach[rng.choice(len(reach), 40, replace=False)]:
        reference = _dense_best(finger, centres[i, j, k])
        assert reference > 0
        assert workspace.index[i, j, k] >= reference * (1 - 1e-9)


def test_unreachable_far_point(workspace: WorkspaceModel, finger: FingerModel) -> None:
    sol = workspace.solve(finger, [0.5, 0.0, 0.0])
    assert not sol.reachable
    assert sol.index == 0.0
    assert float(workspace.index_at(np.array([0.5, 0.0, 0.0]))) == 0.0


def test_solve_refines_to_the_exact_point(workspace: WorkspaceModel, finger: FingerModel) -> None:
    target = finger.fk(np.radians([4, 33, 47, 41])) + 0.001
    sol = workspace.solve(finger, target)
    assert sol.reachable
    assert sol.residual < 1e-6
    np.testing.assert_allclose(finger.fk(sol.joints), target, atol=1e-6)
    assert sol.index == pytest.approx(float(finger.weighted_index(sol.joints)))
    # The interpolated index agrees with the exact one to within a bin's variation.
    assert float(workspace.index_at(target)) == pytest.approx(sol.index, rel=0.1)


def test_gradient_field_points_uphill(workspace: WorkspaceModel) -> None:
    reach = np.argwhere(workspace.index > 0.5 * workspace.index.max())
    centre = workspace.bin_centers()[tuple(reach[len(reach) // 3])]
    g = workspace.gradient_at(centre)
    assert np.linalg.norm(g) > 0
    step = 0.5 * workspace.bin_size * g / np.linalg.norm(g)
    assert float(workspace.index_at(centre + step)) > float(workspace.index_at(centre - step))


def test_cache_round_trip(tmp_path: Path, finger: FingerModel) -> None:
    model, hit = load_or_build(finger, cache_dir=tmp_path, progress=False)
    assert not hit
    assert cache_path(model.key, tmp_path).exists()
    t0 = time.perf_counter()
    again, hit = load_or_build(finger, cache_dir=tmp_path, progress=False)
    assert hit
    assert time.perf_counter() - t0 < 5.0  # generous: the benchmark measures the real figure
    np.testing.assert_array_equal(again.index, model.index)
    np.testing.assert_array_equal(again.joints, model.joints)


def test_the_default_model_is_the_documented_one(
    workspace: WorkspaceModel, finger: FingerModel
) -> None:
    """docs/conventions.md: a 0.25 in bin and 180 samples of the distal link's angle."""
    assert workspace.key == workspace_key(finger, 0.25 * 0.0254, 180)


def test_a_cache_key_is_stable_and_ignores_float_noise_in_the_bin() -> None:
    """A key never changes unless the model or the algorithm's version does (the users' caches
    stay valid across releases); bins equal to 12 decimals (1e-12 m) share a key."""
    small = FingerModel(
        [0.04, 0.03, 0.02], 0.005, [-0.5, 0, 0, 0], [0.5, 1.5, 1.5, 1.5], [0, 0.5, 0.5, 0.5]
    )
    key = workspace_key(small, 0.00635, 180)
    assert key == "407a324a335cc4968a1fabcf6d19f799c977b4b53cb3414343d89e84ca8ef6f2"
    assert workspace_key(small, 0.00635 + 4e-13, 180) == key
    assert workspace_key(small, 0.00635 + 4e-12, 180) != key
    assert workspace_key(small, 0.00635, 181) != key


def test_a_finger_that_bends_back_is_modelled_on_the_other_elbow() -> None:
    """A middle joint that only bends backwards (−1.5…0 rad): every posture is on the negative
    elbow branch, and the model finds them — the stored joints place the fingertip at their
    bins' centres within the limits, with the exact weighted index; built without a floating
    point warning (no arccos outside [−1, 1])."""
    back = FingerModel(
        [0.04, 0.03, 0.02], 0.005, [-0.5, 0.0, -1.5, 0.0], [0.5, 1.5, 0.0, 1.5], [0, 0.5, -0.5, 0.5]
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = build_workspace(back, 0.005)
    assert model.reachable_fraction > 0.05
    reach = model.index > 0
    joints = model.joints[reach]
    np.testing.assert_allclose(back.fk(joints), model.bin_centers()[reach], atol=1e-9)
    assert bool(np.all(back.within_limits(joints)))
    assert float(joints[:, 2].max()) <= 0.0 + 1e-9
    np.testing.assert_allclose(back.weighted_index(joints), model.index[reach], atol=1e-15)


def test_a_finger_solution_is_immutable_and_compared_by_identity() -> None:
    sol = FingerSolution(True, np.zeros(4), 1.0, 0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        sol.index = 2.0  # type: ignore[misc]
    twin = FingerSolution(True, np.zeros(4), 1.0, 0.0)
    assert sol != twin
    assert sol == sol
    assert len({sol, twin}) == 2


def test_cache_key_changes_with_the_model(finger: FingerModel) -> None:
    other = replace(finger, links=finger.links * 1.01)
    assert workspace_key(finger, DEFAULT_BIN, 180) != workspace_key(other, DEFAULT_BIN, 180)
    assert workspace_key(finger, DEFAULT_BIN, 180) != workspace_key(finger, 0.005, 180)


def test_corrupt_cache_entry_is_rebuilt(tmp_path: Path, finger: FingerModel) -> None:
    small = replace(finger, links=finger.links * 0.5)
    model, _ = load_or_build(small, 0.01, cache_dir=tmp_path, progress=False)
    cache_path(model.key, tmp_path).write_bytes(b"not an npz file")
    again, hit = load_or_build(small, 0.01, cache_dir=tmp_path, progress=False)
    assert not hit
    np.testing.assert_array_equal(again.index, model.index)


def test_progress_callback_reaches_total(finger: FingerModel) -> None:
    small = replace(finger, links=finger.links * 0.5)
    seen: list[tuple[int, int]] = []
    build_workspace(small, 0.01, on_progress=lambda d, t: seen.append((d, t)))
    assert seen
    assert seen[-1][0] == seen[-1][1]


def test_seeds_are_the_closest_reachable_neighbour_bins(workspace: WorkspaceModel) -> None:
    """Against a plain scan of the 3 × 3 × 3 block around each point: the closest reachable bin
    (distance rounded to 1e-3 bins), ties broken by the larger stored index."""
    rng = np.random.default_rng(11)
    lo = workspace.origin - 2 * workspace.bin_size
    hi = workspace.origin + (np.array(workspace.shape) + 1) * workspace.bin_size
    points = rng.uniform(lo, hi, size=(400, 3))
    joints, ok = workspace.seeds(points)
    centres = workspace.bin_centers()
    assert 20 < ok.sum() < len(points)
    for p, q, has in zip(points, joints, ok, strict=True):
        near = np.rint((p - workspace.origin) / workspace.bin_size).astype(int)
        best: tuple[float, float] | None = None
        expected = None
        for off in np.ndindex(3, 3, 3):
            b = near + np.array(off) - 1
            if np.any(b < 0) or np.any(b >= workspace.shape) or workspace.index[tuple(b)] <= 0:
                continue
            key = (
                round(float(np.linalg.norm(centres[tuple(b)] - p)) / workspace.bin_size, 3),
                -float(workspace.index[tuple(b)]),
            )
            if best is None or key < best:
                best, expected = key, workspace.joints[tuple(b)]
        assert has == (expected is not None)
        if expected is not None:
            np.testing.assert_array_equal(q, expected)


@pytest.mark.parametrize("flexion_deg", [(80.0, 80.0, 60.0), (85.0, 85.0, 85.0)])
def test_a_tip_behind_the_base_is_reached_through_the_other_abduction_branch(
    workspace: WorkspaceModel, finger: FingerModel, flexion_deg: tuple[float, float, float]
) -> None:
    """Curled past the vertical, the fingertip is behind the base (x < 0) at zero abduction:
    atan2 points the first branch at 180°, outside the abduction range, so only the second
    (negative radial distance) reaches it — the model must have searched both."""
    tip = finger.fk(np.radians([0.0, *flexion_deg]))
    assert tip[0] < 0
    sol = workspace.solve(finger, tip)
    assert sol.reachable
    np.testing.assert_allclose(finger.fk(sol.joints), tip, atol=1e-6)
    assert float(workspace.index_at(tip)) > 0
