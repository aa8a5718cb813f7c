"""On-disk cache of meshes' signed-distance grids, as the workspace models are cached
(:mod:`mansoc.domain.workspace_cache`): ``distance-<key>.npz`` in the same directory, keyed by a
hash of the mesh's vertices and faces and the grid's spacing, margin and band; written
atomically; a corrupt or mismatching entry is rebuilt, never trusted."""

from __future__ import annotations

import contextlib
import hashlib
from pathlib import Path

import numpy as np

from mansoc.domain.distance_grid import DistanceGrid, build_distance_grid
from mansoc.domain.mesh import MeshSurface
from mansoc.domain.workspace_cache import default_cache_dir, load_entry, save_atomically

__all__ = [
    "CLEARANCE_MARGIN",
    "CLEARANCE_SPACING",
    "clearance_grid",
    "grid_key",
    "load_or_build_grid",
]

CLEARANCE_SPACING = 0.003  # m: the grid the links' clearance is sampled from
CLEARANCE_MARGIN = 0.01  # m: exact within 1 cm of the surface (a link farther off is clear)

_VERSION = b"distance-grid 1"  # bumped when the build's definition changes


def grid_key(mesh: MeshSurface, spacing: float, margin: float, band: float | None) -> str:
    """The cache key of a grid: the mesh's exact geometry and the build's parameters."""
    h = hashlib.sha256(_VERSION)
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    h.update(np.array([spacing, margin, margin if band is None else band]).tobytes())
    return h.hexdigest()


def _load(path: Path, key: str) -> DistanceGrid | None:
    data = load_entry(path, key, ("origin", "spacing", "values", "band"))
    if data is None:
        return None
    return DistanceGrid(data["origin"], float(data["spacing"]), data["values"], float(data["band"]))


def _store(path: Path, key: str, grid: DistanceGrid) -> None:
    save_atomically(
        path,
        key=np.array(key),
        origin=grid.origin,
        spacing=np.array(grid.spacing),
        values=grid.values,
        band=np.array(grid.band),
    )


def load_or_build_grid(
    mesh: MeshSurface,
    spacing: float,
    margin: float,
    band: float | None = None,
    *,
    cache_dir: Path | None = None,
) -> tuple[DistanceGrid, bool]:
    """The cached grid of ``mesh``, built on a miss. Returns ``(grid, hit)``."""
    key = grid_key(mesh, spacing, margin, band)
    path = (cache_dir or default_cache_dir()) / f"distance-{key[:32]}.npz"
    cached = _load(path, key)
    if cached is not None:
        return cached, True
    grid = build_distance_grid(mesh, spacing, margin, band)
    with contextlib.suppress(OSError):  # an unwritable cache costs a rebuild, never the run
        _store(path, key, grid)
    return grid, False


def clearance_grid(mesh: MeshSurface, *, cache_dir: Path | None = None) -> DistanceGrid:
    """The grid the links' clearance from ``mesh`` is sampled from — the planner's and a hand
    proxy's alike, so each finds the other's in the cache."""
    return load_or_build_grid(mesh, CLEARANCE_SPACING, CLEARANCE_MARGIN, cache_dir=cache_dir)[0]
