from __future__ import annotations

import dataclasses
import itertools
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


def _dense_scan(finger: FingerModel, points: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """For each point ``(N, 3)``: the best weighted index over ``n`` samples of the distal
    link's angle on each abduction branch and elbow (postures solved in closed form here, kept
    where the finger's own fk puts the tip at the point within its limits), and the largest
    number of feasible samples on any one branch (the width of its self-motion, in samples)."""
    l1, l2, l3 = (float(x) for x in finger.links)
    phi3 = np.linspace(-np.pi, np.pi, n, endpoint=False)[None, :]
    best = np.zeros(len(points))
    width = np.zeros(len(points), dtype=int)
    for side in (1.0, -1.0):
        rho = (side * np.hypot(points[:, 0], points[:, 1]) - finger.abduction_offset)[:, None]
        wx, wy = rho - l3 * np.cos(phi3), points[:, 2:3] - l3 * np.sin(phi3)
        c2 = (wx**2 + wy**2 - l1**2 - l2**2) / (2 * l1 * l2)
        q0 = np.arctan2(side * points[:, 1], side * points[:, 0])[:, None]
        for elbow in (1.0, -1.0):
            q2 = elbow * np.arccos(np.clip(c2, -1.0, 1.0))
            q1 = np.arctan2(wy, wx) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
            q = np.stack([np.broadcast_to(q0, c2.shape), q1, q2, phi3 - q1 - q2], axis=-1)
            q = (q + np.pi) % (2 * np.pi) - np.pi
            ok = (np.abs(c2) <= 1.0) & np.all(
                (q >= finger.joint_min) & (q <= finger.joint_max), axis=-1
            )
            rows, cols = np.nonzero(ok)
            there = np.linalg.norm(finger.fk(q[rows, cols]) - points[rows], axis=-1) < 1e-9
            rows, cols = rows[there], cols[there]
            value = np.zeros(ok.shape)
            value[rows, cols] = finger.weighted_index(q[rows, cols])
            best = np.maximum(best, value.max(axis=1))
            width = np.maximum(width, np.bincount(rows, minlength=len(points)))
    return best, width


def test_stored_solution_is_never_beaten_by_a_dense_scan_of_the_self_motion(
    workspace: WorkspaceModel, finger: FingerModel
) -> None:
    """At 40 reachable bins: 20,001 samples of the self-motion per branch never find a better
    posture than the stored one (the model samples 180 and refines between the best two)."""
    rng = np.random.default_rng(2)
    reach = np.argwhere(workspace.index > 0)
    bins = tuple(reach[rng.choice(len(reach), 40, replace=False)].T)
    reference, _ = _dense_scan(finger, workspace.bin_centers()[bins], 20001)
    assert bool(np.all(reference > 0))
    assert bool(np.all(workspace.index[bins] >= reference * (1 - 1e-9)))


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
    """One report per chunk of 1024 bins: strictly increasing by at most a chunk, the total
    unchanged, the last the total."""
    small = replace(finger, links=finger.links * 0.5)
    seen: list[tuple[int, int]] = []
    build_workspace(small, 0.01, on_progress=lambda d, t: seen.append((d, t)))
    assert len(seen) >= 2
    done = [d for d, _ in seen]
    assert len({t for _, t in seen}) == 1
    assert done[0] == 1024
    assert all(0 < b - a <= 1024 for a, b in itertools.pairwise(done))
    assert seen[-1][0] == seen[-1][1]


_SMALL = FingerModel(
    [0.0325, 0.02, 0.0175],
    0.005,
    np.radians([-30.0, -20.0, 0.0, 0.0]),
    np.radians([30.0, 90.0, 100.0, 90.0]),
    np.radians([0.0, 35.0, 50.0, 45.0]),
)


@pytest.fixture(scope="module")
def small_model() -> WorkspaceModel:
    """The model of :data:`_SMALL` at 6 mm bins."""
    return build_workspace(_SMALL, 0.006)


def test_every_bin_of_a_small_finger_against_a_dense_scan(small_model: WorkspaceModel) -> None:
    """Every bin of a small finger's small_model (6 mm bins) against a 1° scan of its self-motion: a
    bin whose self-motion is 4° wide or more is reachable in the model, and no stored index is
    beaten by the scan. (The small_model samples every 2° and refines around the best sample: a bin
    reachable only through a narrower interval can be missed; docs/conventions.md.)"""
    centres = small_model.bin_centers().reshape(-1, 3)
    stored = small_model.index.ravel()
    reference, width = _dense_scan(_SMALL, centres, 360)
    wide = (width >= 4) & (reference > 1e-12)
    assert wide.sum() > 500
    assert bool(np.all(stored[wide] > 0))
    found = stored > 0
    assert bool(np.all(stored[found] >= reference[found] * (1 - 1e-9)))
    missed = (reference > 1e-12) & ~found
    assert missed.sum() <= 0.05 * found.sum()


def test_the_grid_keeps_one_to_two_bins_around_every_posture(small_model: WorkspaceModel) -> None:
    """The grid covers the reachable set with a margin: over 200,000 random postures the
    fingertip keeps between half a bin and two bins from each face of the grid's centres."""
    rng = np.random.default_rng(1)
    tips = _SMALL.fk(rng.uniform(_SMALL.joint_min, _SMALL.joint_max, (200_000, 4)))
    pos = (tips - small_model.origin) / small_model.bin_size
    below, above = pos.min(axis=0), (np.array(small_model.shape) - 1) - pos.max(axis=0)
    assert bool(np.all((below > 0.5) & (below < 2.0))), below
    assert bool(np.all((above > 0.5) & (above < 2.0))), above
    assert small_model.shape == (
        small_model.index.shape[0],
        small_model.index.shape[1],
        small_model.index.shape[2],
    )
    assert len(set(small_model.shape)) == 3  # three different extents: no axis copied from another


@pytest.mark.parametrize("bin_size", [0.0, -0.005, float("nan"), float("inf")])
def test_a_bin_size_must_be_positive_and_finite(bin_size: float) -> None:
    with pytest.raises(ValueError, match="bin size"):
        build_workspace(_SMALL, bin_size)


def _scan_seed(model: WorkspaceModel, p: np.ndarray) -> np.ndarray | None:
    """The seed of point ``p`` by a plain scan of the 3 × 3 × 3 block around its nearest bin:
    the closest reachable bin (distance rounded to 1e-3 bins), ties broken by the larger
    stored index."""
    centres = model.bin_centers()
    near = np.rint((p - model.origin) / model.bin_size).astype(int)
    best: tuple[float, float] | None = None
    expected = None
    for off in np.ndindex(3, 3, 3):
        b = near + np.array(off) - 1
        if np.any(b < 0) or np.any(b >= model.shape) or model.index[tuple(b)] <= 0:
            continue
        key = (
            round(float(np.linalg.norm(centres[tuple(b)] - p)) / model.bin_size, 3),
            -float(model.index[tuple(b)]),
        )
        if best is None or key < best:
            best, expected = key, model.joints[tuple(b)]
    return expected


def _check_seeds(model: WorkspaceModel, points: np.ndarray) -> int:
    joints, ok = model.seeds(points)
    for p, q, has in zip(points, joints, ok, strict=True):
        expected = _scan_seed(model, p)
        assert has == (expected is not None)
        if expected is not None:
            np.testing.assert_array_equal(q, expected)
        else:
            assert bool(np.all(np.isnan(q)))
    return int(ok.sum())


def test_seeds_are_the_closest_reachable_neighbour_bins(workspace: WorkspaceModel) -> None:
    rng = np.random.default_rng(11)
    lo = workspace.origin - 2 * workspace.bin_size
    hi = workspace.origin + (np.array(workspace.shape) + 1) * workspace.bin_size
    points = rng.uniform(lo, hi, size=(400, 3))
    assert 20 < _check_seeds(workspace, points) < len(points)


def _handmade(seed: int = 4) -> WorkspaceModel:
    """A 5 × 4 × 6 model of made-up values: reachable bins on every face and corner (which a
    built model never has), equal indices to tie, one unreachable bin in three."""
    rng = np.random.default_rng(seed)
    shape = (5, 4, 6)
    index = rng.choice([0.0, 0.5, 1.0, 2.0], size=shape, p=[0.34, 0.22, 0.22, 0.22])
    index[0, 0, 0] = index[-1, -1, -1] = 2.0
    joints = rng.uniform(-1, 1, (*shape, 4))
    joints[index == 0] = np.nan
    return WorkspaceModel("handmade", np.array([0.1, -0.2, 0.05]), 0.01, index, joints)


def test_seeds_of_a_handmade_model_at_its_faces_and_outside() -> None:
    """The same scan on a model with reachable bins at its faces: points inside, on the faces
    and up to two bins outside (where part of the block is off the grid), and one point each
    exactly at a bin centre and halfway between two."""
    model = _handmade()
    rng = np.random.default_rng(12)
    lo = model.origin - 2 * model.bin_size
    hi = model.origin + (np.array(model.shape) + 1) * model.bin_size
    points = rng.uniform(lo, hi, size=(600, 3))
    exact = model.origin + model.bin_size * np.array([[0, 0, 0], [4, 3, 5], [2.5, 1, 3]])
    assert 100 < _check_seeds(model, np.vstack([points, exact])) < len(points)
    # seed() of one point is seeds()' answer for it.
    for p in exact:
        one = model.seed(p)
        joints, ok = model.seeds(p[None])
        if ok[0]:
            assert one is not None
            np.testing.assert_array_equal(one, joints[0])
        else:
            assert one is None


def test_an_exact_tie_goes_to_the_first_bin_of_the_block_scan() -> None:
    """Two neighbours at the same distance with the same index: the seed is the first of them
    in the block's row-major scan (DESIGN.md §3.9: a fixed order, never round-off)."""
    model = _handmade()
    model.index[2, 1, 3] = model.index[3, 1, 3] = 1.0
    model.joints[2, 1, 3], model.joints[3, 1, 3] = 0.1, 0.2
    model.index[2:4, 0:3, 2:5][model.index[2:4, 0:3, 2:5] == 0] = 0.5
    halfway = model.origin + model.bin_size * np.array([2.5, 1.0, 3.0])
    joints, ok = model.seeds(halfway[None])
    assert ok[0]
    np.testing.assert_array_equal(joints[0], np.full(4, 0.1))


def test_index_and_gradient_lookups_keep_the_points_shape() -> None:
    """``index_at`` of points ``(..., 3)`` is ``(...)``, ``gradient_at`` ``(..., 3)``, each
    point's value its own: the index at a bin centre is the bin's, between two centres the
    mean (trilinear), and 0 outside the grid."""
    model = _handmade()
    c = model.bin_centers()
    grid = np.stack([c[1, 1, 1], c[2, 1, 1], c[3, 2, 4], c[3, 2, 4] + [0, 0, 0.005]])
    values = model.index_at(grid)
    assert values.shape == (4,)
    expected = [model.index[1, 1, 1], model.index[2, 1, 1], model.index[3, 2, 4]]
    np.testing.assert_allclose(values[:3], expected, atol=1e-12)
    mean = 0.5 * (model.index[3, 2, 4] + model.index[3, 2, 5])
    assert values[3] == pytest.approx(mean, abs=1e-12)
    assert float(model.index_at(model.origin - 0.05)) == 0.0
    block = grid.reshape(2, 2, 3)
    np.testing.assert_array_equal(model.index_at(block), values.reshape(2, 2))
    gradients = model.gradient_at(grid)
    assert gradients.shape == (4, 3)
    np.testing.assert_array_equal(model.gradient_at(block), gradients.reshape(2, 2, 3))
    for p, g in zip(grid, gradients, strict=True):
        np.testing.assert_array_equal(model.gradient_at(p), g)
    # The gradient field is the central difference of the index over the bins.
    i, j, k = 2, 1, 3
    central = (model.index[i + 1, j, k] - model.index[i - 1, j, k]) / (2 * model.bin_size)
    assert model.gradient_at(c[i, j, k])[0] == pytest.approx(central, abs=1e-9)


def test_a_model_shows_its_grid_not_its_caches() -> None:
    model = _handmade()
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.bin_size = 0.02  # type: ignore[misc]
    text = repr(model)
    assert "RegularGridInterpolator" not in text
    assert "_kernel_arguments" not in text
    with pytest.raises(TypeError):
        WorkspaceModel(  # type: ignore[call-arg]
            "k", model.origin, 0.01, model.index, model.joints, _kernel_arguments={}
        )
    assert model != _handmade()  # compared by identity: the arrays are not compared


def test_a_point_beyond_the_fingers_reach_is_not_reached(
    workspace: WorkspaceModel, finger: FingerModel
) -> None:
    """2 mm beyond the outstretched fingertip the neighbouring bins still seed a solution, but
    its refinement stops about 2 mm short: not reached at the 1 µm default (nor through
    ``solve_arrays``' own default). A point inside is refined to a tenth of the tolerance."""
    reach = finger.abduction_offset + float(finger.links.sum())
    tip = np.array([reach + 0.002, 0.0, 0.0])
    sol = workspace.solve(finger, tip)
    assert not sol.reachable
    assert sol.residual == pytest.approx(0.002, abs=2e-4)
    assert not workspace.solve_many(finger, tip[None])[0].reachable
    reachable, joints, index, residual = workspace.solve_arrays(finger, tip[None])
    assert not reachable[0]
    assert index[0] == 0.0
    assert residual[0] == pytest.approx(0.002, abs=2e-4)
    inside = finger.fk(np.radians([4, 33, 47, 41]))
    reachable, joints, index, residual = workspace.solve_arrays(finger, inside[None])
    assert reachable[0]
    assert residual[0] < 1e-7  # refined to a tenth of the tolerance
    assert index[0] == pytest.approx(float(finger.weighted_index(joints[0])), rel=1e-12)
    # Points in a batch are answered as one at a time.
    batch = np.stack([inside, tip, inside + 0.002])
    many = workspace.solve_many(finger, batch)
    assert [s.reachable for s in many] == [True, False, True]
    for p, s in zip(batch, many, strict=True):
        one = workspace.solve(finger, p)
        assert one.reachable == s.reachable
        np.testing.assert_allclose(one.joints, s.joints, atol=1e-12)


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
