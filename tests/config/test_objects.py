"""The shipped mesh objects (configs/objects/): made by the script beside them, closed, and
with the sizes the script says."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
import trimesh

from mansoc.config.meshes import load_mesh
from tests.conftest import CONFIGS

OBJECTS = CONFIGS / "objects"


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_objects", OBJECTS / "make_objects.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_shipped_objects_are_the_scripts(tmp_path: Path) -> None:
    script = _script()
    written = script.write(tmp_path)
    shipped_names = {p.name for p in OBJECTS.iterdir() if p.suffix in (".stl", ".ply")}
    assert {p.name for p in written} == shipped_names
    for path in written:
        shipped = load_mesh(OBJECTS / path.name).surface
        made = load_mesh(path).surface
        assert shipped.faces.shape == made.faces.shape, path.name
        np.testing.assert_allclose(shipped.vertices, made.vertices, atol=1e-7, err_msg=path.name)


@pytest.mark.parametrize(
    ("name", "volume", "rho"),
    [
        ("cylinder.stl", math.pi * 0.0508**2 * 0.3, 0.0508),
        ("box.stl", 0.08 * 0.06 * 0.05, 0.025),
        ("bottle.ply", None, 0.035),
        ("mug.ply", None, 0.04),
        ("tool.ply", None, 0.015),
    ],
)
def test_each_object_is_closed_and_sized(name: str, volume: float | None, rho: float) -> None:
    loaded = load_mesh(OBJECTS / name)
    assert loaded.warnings == ()
    assert loaded.surface.watertight
    assert (loaded.surface.neighbours >= 0).all()
    assert loaded.volume is not None
    assert loaded.volume > 0
    if volume is not None:  # the 256-gon's area is 0.01 % under the circle's
        assert loaded.volume == pytest.approx(volume, rel=2e-4)
    assert loaded.surface.torque_scale == pytest.approx(rho, rel=2e-3)
    # The object frame is at the solid's centre of mass.
    moved = trimesh.Trimesh(loaded.surface.vertices, loaded.surface.faces, process=False)
    np.testing.assert_allclose(moved.center_mass, 0.0, atol=1e-9)
