"""A mesh object's convex parts, for the physics (docs/meshes.md, Meshes in physics).

MuJoCo collides a mesh geom as its convex hull, so a non-convex object (a mug's handle and its
open top, a tool's head across its handle) is given to it as the union of convex parts: CoACD's
approximate convex decomposition (collision-aware, by tree search), run with fixed parameters
and seed. A mesh that is convex already (a box, a cylinder) is its own single part, with no
decomposition. The parts are cached on disk beside the workspace models and distance grids as
``convex-<key>.npz``, keyed by a hash of the mesh's vertices and faces and the parameters
(written atomically; a corrupt or mismatching entry is made again, never trusted): CoACD takes
seconds to a minute for a mesh of a few thousand faces, a cached load milliseconds.
"""

from __future__ import annotations

import contextlib
import hashlib
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray

from mansoc.domain.workspace_cache import default_cache_dir, load_entry, save_atomically

__all__ = ["DECOMPOSITION", "convex_parts", "parts_key"]

FloatArray = NDArray[np.float64]

DECOMPOSITION: dict[str, float | int] = {
    "threshold": 0.1,  # CoACD's concavity bound, relative to the mesh's size
    "max_convex_hull": 16,
    "resolution": 500,
    "preprocess_resolution": 30,
    "mcts_nodes": 10,
    "mcts_iterations": 40,
    "seed": 1,
}
"""CoACD's parameters: coarse enough for a mug in about fifteen seconds on two cores, fine
enough that the parts follow a fingertip-sized feature (a handle)."""

_VERSION = b"convex-parts 1"  # bumped when the decomposition's definition changes


def parts_key(vertices: FloatArray, faces: NDArray[np.int64]) -> str:
    """The cache key of a mesh's parts: its exact geometry and the decomposition's
    parameters."""
    h = hashlib.sha256(_VERSION)
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    h.update(repr(sorted(DECOMPOSITION.items())).encode())
    return h.hexdigest()


def _decompose(mesh: trimesh.Trimesh) -> list[FloatArray]:
    import coacd  # heavy, and needed only on a miss

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), **DECOMPOSITION)
    return [np.asarray(v, dtype=float) for v, _ in parts]


def convex_parts(
    vertices: FloatArray, faces: NDArray[np.int64], *, cache_dir: Path | None = None
) -> tuple[FloatArray, ...]:
    """The convex parts of the closed mesh ``vertices``, ``faces`` (m): each part its hull's
    vertices ``(n, 3)``; the mesh's own vertices alone when it is convex (module doc)."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    mesh = trimesh.Trimesh(v, f, process=False)
    if mesh.is_convex:
        return (v,)
    key = parts_key(v, f)
    path = (cache_dir or default_cache_dir()) / f"convex-{key[:32]}.npz"
    data = load_entry(path, key, ("points", "sizes"))
    if data is not None:
        bounds = np.cumsum(data["sizes"])[:-1]
        return tuple(np.split(np.asarray(data["points"], dtype=float), bounds))
    parts = _decompose(mesh)
    with contextlib.suppress(OSError):  # an unwritable cache costs a decomposition, never the run
        save_atomically(
            path,
            key=np.array(key),
            points=np.concatenate(parts),
            sizes=np.array([len(p) for p in parts], dtype=np.int64),
        )
    return tuple(parts)
