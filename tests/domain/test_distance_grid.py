"""The mesh's signed-distance grid: exact at its nodes within the band, signed right
everywhere, close between nodes, never less than the margin outside."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from mansoc.domain.distance_grid import build_distance_grid
from mansoc.domain.mesh import MeshSurface

BOX = trimesh.creation.box((0.08, 0.06, 0.05))
SURFACE = MeshSurface.from_arrays(BOX.vertices, BOX.faces)
GRID = build_distance_grid(SURFACE, spacing=0.002, margin=0.01)


def _box_distance(p: np.ndarray) -> np.ndarray:
    """The box's exact signed distance (negative inside)."""
    half = np.array([0.04, 0.03, 0.025])
    q = np.abs(p) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(np.max(q, axis=-1), 0.0)
    return np.asarray(outside + inside)


def test_nodes_are_exact_within_the_band() -> None:
    idx = np.indices(GRID.values.shape).reshape(3, -1).T
    nodes = GRID.origin + GRID.spacing * idx
    exact = _box_distance(nodes)
    near = np.abs(exact) < GRID.band - 1e-9
    values = GRID.values.reshape(-1)
    np.testing.assert_allclose(values[near], exact[near], atol=1e-12)
    # Beyond the band: ±band, signed by the flood fill.
    assert np.all(np.abs(values[~near]) == pytest.approx(GRID.band))
    assert np.all(np.sign(values[~near]) == np.sign(exact[~near]))


def test_samples_are_close_and_signed_right() -> None:
    rng = np.random.default_rng(3)
    points = rng.uniform([-0.045, -0.035, -0.03], [0.045, 0.035, 0.03], size=(2000, 3))
    exact = _box_distance(points)
    sampled = GRID.sample(points)
    banded = np.abs(exact) < GRID.band - GRID.spacing  # beyond the band: "at least the band"
    assert banded.sum() > 1000
    assert np.abs(sampled[banded] - exact[banded]).max() < GRID.spacing / 4
    deep = ~banded
    assert np.all(np.abs(sampled[deep]) >= GRID.band - GRID.spacing)
    clear = np.abs(exact) > GRID.spacing  # away from the surface the sign is never wrong
    assert np.all(np.sign(sampled[clear]) == np.sign(exact[clear]))


def test_a_sample_outside_the_grid_is_at_least_the_margin() -> None:
    far = np.array([[1.0, 0.0, 0.0], [0.0, -0.5, 0.3]])
    assert np.all(GRID.sample(far) >= 0.01)
    assert GRID.sample(np.zeros((2, 2, 3))).shape == (2, 2)


def test_a_mesh_cylinders_nodes_are_the_brute_force_distance() -> None:
    """Every triangle against every sampled node (no bounding boxes), signed by trimesh's
    inside test: the grid's values within the band, on a curved mesh with sharp rims."""
    from mansoc.domain.distance_grid import _closest_on_triangle

    cyl = trimesh.creation.cylinder(0.0508, 0.1, sections=64)
    s = MeshSurface.from_arrays(cyl.vertices, cyl.faces)
    grid = build_distance_grid(s, spacing=0.003, margin=0.009)
    rng = np.random.default_rng(5)
    idx = rng.integers(0, np.array(grid.values.shape), size=(300, 3))
    nodes = grid.origin + grid.spacing * idx
    nearest = np.min(
        [
            np.linalg.norm(nodes - _closest_on_triangle(nodes, s.triangle(f))[0], axis=1)
            for f in range(len(s.faces))
        ],
        axis=0,
    )
    exact = np.where(cyl.contains(nodes), -nearest, nearest)
    near = np.abs(exact) < grid.band - 1e-9
    assert near.sum() > 20
    np.testing.assert_allclose(grid.values[tuple(idx[near].T)], exact[near], atol=1e-12)


def test_the_grid_is_cached_and_a_corrupt_entry_rebuilt(tmp_path: Path) -> None:
    from mansoc.domain.distance_grid_cache import load_or_build_grid

    built, hit = load_or_build_grid(SURFACE, 0.002, 0.01, cache_dir=tmp_path)
    assert not hit
    loaded, hit = load_or_build_grid(SURFACE, 0.002, 0.01, cache_dir=tmp_path)
    assert hit
    np.testing.assert_array_equal(loaded.values, built.values)
    np.testing.assert_array_equal(loaded.values, GRID.values)
    _, hit = load_or_build_grid(SURFACE, 0.003, 0.01, cache_dir=tmp_path)  # another spacing
    assert not hit
    for entry in tmp_path.glob("distance-*.npz"):
        entry.write_bytes(b"not an npz")
    again, hit = load_or_build_grid(SURFACE, 0.002, 0.01, cache_dir=tmp_path)
    assert not hit
    np.testing.assert_array_equal(again.values, GRID.values)
