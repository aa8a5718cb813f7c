"""Mesh files through trimesh: every supported format read to the same surface, the object frame
at the centre of mass, and each bad file refused with one line naming it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from mansoc.config.meshes import MAX_FACES, load_mesh
from mansoc.errors import ConfigError

R, L = 0.0508, 0.3


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".glb"])
def test_every_format_gives_the_cylinder(tmp_path: Path, suffix: str) -> None:
    cyl = trimesh.creation.cylinder(R * 1e3, L * 1e3, sections=64)  # in millimetres
    cyl.apply_translation([10.0, -5.0, 40.0])  # off the origin: the frame goes to its centre
    path = tmp_path / f"cylinder{suffix}"
    cyl.export(path)
    loaded = load_mesh(path, scale=1e-3)
    s = loaded.surface
    assert loaded.warnings == ()
    assert s.watertight
    assert (s.neighbours >= 0).all()  # the STL's repeated vertices are merged
    np.testing.assert_allclose(loaded.center_in_file, [10.0, -5.0, 40.0], atol=1e-6)
    np.testing.assert_allclose(s.vertices.min(axis=0)[2], -L / 2, atol=1e-9)
    assert loaded.volume == pytest.approx(cyl.volume * 1e-9, rel=1e-6)  # float32 files
    assert s.torque_scale == pytest.approx(R, rel=2e-3)


def test_an_open_mesh_warns_and_takes_its_surface_centroid(tmp_path: Path) -> None:
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    box.update_faces(np.arange(len(box.faces)) >= 2)  # one side open
    path = tmp_path / "open.ply"
    box.export(path)
    loaded = load_mesh(path)
    assert len(loaded.warnings) == 1
    assert "not closed" in loaded.warnings[0]
    assert loaded.volume is None
    assert not loaded.surface.watertight
    areas = box.area_faces
    expected = areas @ box.triangles_center / areas.sum()
    np.testing.assert_allclose(loaded.center_in_file, expected, atol=1e-12)


def test_a_given_centre_is_used(tmp_path: Path) -> None:
    path = tmp_path / "box.obj"
    trimesh.creation.box((0.1, 0.1, 0.1)).export(path)
    loaded = load_mesh(path, center=[0.05, 0.0, 0.0])
    np.testing.assert_allclose(loaded.surface.vertices.max(axis=0), [0.0, 0.05, 0.05])


def _obj(path: Path, vertices: list[str], faces: list[str]) -> Path:
    path.write_text("".join(f"v {v}\n" for v in vertices) + "".join(f"f {f}\n" for f in faces))
    return path


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d / "missing.stl", "no such file"),
        (lambda d: (d / "mesh.txt").write_text("x") and d / "mesh.txt", "not a mesh file"),
        (lambda d: (d / "junk.stl").write_bytes(b"\x00\x01junk" * 3) and d / "junk.stl", "mesh"),
        (lambda d: _obj(d / "empty.obj", [], []), "empty"),
        (
            lambda d: _obj(d / "nan.obj", ["0 0 0", "1 0 0", "0 nan 0"], ["1 2 3"]),
            "NaN or infinite",
        ),
        (
            lambda d: _obj(d / "flat.obj", ["0 0 0", "1 0 0", "2 0 0"], ["1 2 3"]),
            "degenerate",
        ),
    ],
)
def test_bad_files_are_one_line_naming_the_file(tmp_path: Path, make: object, message: str) -> None:
    path = make(tmp_path)  # type: ignore[operator]
    with pytest.raises(ConfigError, match=message) as info:
        load_mesh(path)
    text = str(info.value)
    assert "\n" not in text
    assert str(path) in text
    assert "object.file" in text


def test_a_huge_mesh_is_refused(tmp_path: Path) -> None:
    big = trimesh.creation.icosphere(7)  # 327,680 faces
    assert len(big.faces) > MAX_FACES
    path = tmp_path / "big.ply"
    big.export(path)
    with pytest.raises(ConfigError, match=f"more than {MAX_FACES}"):
        load_mesh(path)
