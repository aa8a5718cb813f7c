"""A mesh object's convex parts for the physics: a convex mesh is its own part, a non-convex
one CoACD's parts (cached on disk, a corrupt entry made again), and MuJoCo takes the scene."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh

from mansoc.domain.mesh import MeshSurface
from mansoc.io.proxies.sim import convex
from mansoc.io.proxies.sim.convex import convex_parts
from mansoc.io.proxies.sim.hand import sim_mesh
from mansoc.io.proxies.sim.world import SimWorld
from tests.conftest import CONFIGS

BOX = trimesh.creation.box((0.08, 0.06, 0.05))
# An L: two boxes side by side, one taller — not convex.
L_SHAPE = trimesh.boolean.union(
    [
        trimesh.creation.box((0.04, 0.04, 0.04)),
        trimesh.creation.box(
            (0.04, 0.04, 0.10),
            transform=trimesh.transformations.translation_matrix([0.04, 0, 0.03]),
        ),
    ],
    engine="manifold",
)


def test_a_convex_mesh_is_its_own_part(tmp_path: Path) -> None:
    parts = convex_parts(BOX.vertices, BOX.faces, cache_dir=tmp_path)
    assert len(parts) == 1
    np.testing.assert_array_equal(parts[0], BOX.vertices)
    assert not list(tmp_path.iterdir())  # nothing to decompose, nothing cached


def test_a_non_convex_mesh_is_decomposed_once_and_cached(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert not L_SHAPE.is_convex
    parts = convex_parts(L_SHAPE.vertices, L_SHAPE.faces, cache_dir=tmp_path)
    assert len(parts) >= 2
    hulls = [trimesh.convex.convex_hull(p) for p in parts]
    # The parts cover the L and hardly more: their hulls' volumes add up to about its own.
    total = sum(h.volume for h in hulls)
    assert 0.95 * L_SHAPE.volume <= total <= 1.15 * L_SHAPE.volume
    assert L_SHAPE.convex_hull.volume > 1.2 * L_SHAPE.volume  # its hull: 1.21 times it
    (entry,) = tmp_path.glob("convex-*.npz")

    def refuse(_: object) -> None:
        raise AssertionError("decomposed again: the cache was not used")

    monkeypatch.setattr(convex, "_decompose", refuse)
    again = convex_parts(L_SHAPE.vertices, L_SHAPE.faces, cache_dir=tmp_path)
    assert len(again) == len(parts)
    for a, b in zip(again, parts, strict=True):
        np.testing.assert_array_equal(a, b)
    monkeypatch.undo()
    entry.write_bytes(b"not an npz")  # a corrupt entry is made again, never trusted
    remade = convex_parts(L_SHAPE.vertices, L_SHAPE.faces, cache_dir=tmp_path)
    assert len(remade) >= 2


def test_a_mesh_in_the_physics_has_its_mass_inertia_and_parts(utah_mit) -> None:  # type: ignore[no-untyped-def]
    from mansoc.domain.geometry import Transform

    surface = MeshSurface.from_arrays(BOX.vertices, BOX.faces)
    obj = sim_mesh(surface, 0.3, 0.5)
    world = SimWorld(utah_mit, obj, Transform.from_xyz_rpy([-0.2, 0.0, 0.0], [0, 0, 0]))
    body = world.model.body("object")
    assert float(world.model.body_mass[body.id]) == pytest.approx(0.3)
    a, b, c = 0.08, 0.06, 0.05  # the box's principal moments, m/12 (b² + c²) …
    expected = sorted(0.3 / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b]))
    np.testing.assert_allclose(sorted(world.model.body_inertia[body.id]), expected, rtol=1e-9)
    geoms = np.flatnonzero(world.model.geom_bodyid == body.id)
    assert len(geoms) == 1
    assert int(world.model.geom_type[geoms[0]]) == mujoco.mjtGeom.mjGEOM_MESH


@pytest.mark.slow
def test_the_mug_is_many_parts() -> None:
    """The shipped mug: its handle and its hollow make it far from convex. (Into the session's
    cache, where the MuJoCo hold of the mug finds it.)"""
    from mansoc.config.meshes import load_mesh

    mug = load_mesh(CONFIGS / "objects" / "mug.ply").surface  # in the object frame, as run
    parts = convex_parts(mug.vertices, mug.faces)
    assert len(parts) >= 6
