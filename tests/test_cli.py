"""End to end: the installed ``mansoc`` command in a subprocess."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

from tests.conftest import CONFIGS


def mansoc(*args: str, cache: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MANSOC_CACHE_DIR": str(cache)}
    return subprocess.run(
        [sys.executable, "-m", "mansoc.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )


def refused(out: subprocess.CompletedProcess[str]) -> str:
    """The one line a refused command (exit 2, no traceback) prints on stderr."""
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    return lines[0]


def test_help_lists_commands(cache_dir: Path) -> None:
    out = mansoc("--help", cache=cache_dir)
    assert out.returncode == 0
    for cmd in ("evaluate", "validate", "schema"):
        assert cmd in out.stdout


def test_evaluate_antipodal_pair(cache_dir: Path) -> None:
    out = mansoc("evaluate", str(CONFIGS / "antipodal.yaml"), cache=cache_dir)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["rank"] == 5
    assert data["error"] == pytest.approx(2.0, abs=1e-12)
    assert data["epsilon"] == 0.0
    assert len(data["requirements"]) == 12
    unmet = {r["label"] for r in data["requirements"] if r["error"] > 1e-9}
    assert unmet == {"+tx", "-tx"}
    assert data["fingers"] == []


def test_evaluate_four_finger_grasp(cache_dir: Path) -> None:
    out = mansoc("evaluate", "-q", str(CONFIGS / "fig10_four_fingers.yaml"), cache=cache_dir)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["rank"] == 6
    assert data["epsilon"] > 0
    assert [f["name"] for f in data["fingers"]] == ["index", "middle", "ring", "thumb"]
    for finger in data["fingers"]:
        assert finger["reachable"]
        assert len(finger["joints"]) == 4
        assert finger["index"] > 0
    c = data["contacts"][3]
    assert c["position"] == pytest.approx([0.0, -0.0508, 0.0], abs=1e-12)
    assert c["normal"] == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)


def test_validate_and_schema(cache_dir: Path, tmp_path: Path) -> None:
    out = mansoc("validate", str(CONFIGS / "fig9_two_fingers_3d.yaml"), cache=cache_dir)
    assert out.returncode == 0
    assert "ok" in out.stdout
    schema = json.loads(mansoc("schema", cache=cache_dir).stdout)
    import yaml

    jsonschema.validate(yaml.safe_load((CONFIGS / "fig10_four_fingers.yaml").read_text()), schema)


@pytest.mark.parametrize(
    ("text", "field"),
    [
        (
            "name: t\nobject: {shape: cylinder, radius: 0.05, friction: 0.5}\ncontacts: [{name: c, start: {u: 0}, finger: pinky}]\nhand: {frame: {position: [0, 0, 0]}}\n",
            "contacts[0].finger",
        ),
        (
            "name: t\nobject: {shape: cylinder, radius: 0.05, friction: -1}\ncontacts: [{name: c, start: {u: 0}}]\n",
            "object.friction",
        ),
        ("{{{", "YAML syntax error"),
    ],
)
def test_bad_config_exits_2_with_one_line(
    cache_dir: Path, tmp_path: Path, text: str, field: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    for cmd in ("evaluate", "validate"):
        out = mansoc(cmd, str(path), cache=cache_dir)
        line = refused(out)
        assert out.stdout == ""
        assert str(path) in line
        assert field in line


def test_bad_arguments_exit_2(cache_dir: Path) -> None:
    out = mansoc("evaluate", cache=cache_dir)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    out = mansoc("frobnicate", cache=cache_dir)
    assert out.returncode == 2


@pytest.mark.parametrize(
    "case", ["unknown top key", "nan radius", "binary", "empty", "finger twice"]
)
def test_bad_config_run_exits_2_and_writes_nothing(
    cache_dir: Path, tmp_path: Path, case: str
) -> None:
    from tests.test_config import BAD

    text, expected = BAD[case]
    path = tmp_path / "bad.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    out = tmp_path / "out"
    res = mansoc("run", str(path), "--out", str(out), cache=cache_dir)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1
    assert expected in lines[0]
    assert "Traceback" not in res.stderr
    assert not out.exists()


def test_every_bad_config_run_exits_2_with_one_line_and_writes_nothing(
    cache_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """All the malformed experiment files of test_config, through the CLI's own entry point
    (in-process: the same code as the console script, without 40 interpreter start-ups)."""
    from mansoc.cli import main
    from tests.test_config import BAD

    assert len(BAD) >= 30
    for case, (text, expected) in BAD.items():
        path = tmp_path / f"bad-{len(case)}.yaml"
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        out = tmp_path / "out"
        code = main(["run", str(path), "--out", str(out), "-q"])
        err = capsys.readouterr().err
        assert code == 2, case
        lines = err.strip().splitlines()
        assert len(lines) == 1, (case, err)
        assert expected in lines[0], (case, lines[0])
        assert "Traceback" not in err
        assert not out.exists(), case


def test_mesh_reports_a_shipped_object(cache_dir: Path) -> None:
    out = mansoc("mesh", str(CONFIGS / "objects" / "mug.ply"), cache=cache_dir)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["closed"] is True
    assert data["faces"] == 1564
    assert data["boundary_edges"] == 0
    assert data["torque_scale_m"] == pytest.approx(0.04, rel=1e-3)
    assert data["warnings"] == []


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("missing.stl", None, "no such file"),
        ("junk.stl", "solid nothing here\n", "mesh"),
        ("empty.obj", "", "empty"),
        ("nan.obj", "v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n", "NaN or infinite"),
        ("flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", "degenerate"),
        ("mesh.txt", "x", "not a mesh file"),
    ],
)
def test_a_bad_mesh_exits_2_with_one_line(
    cache_dir: Path, tmp_path: Path, name: str, text: str | None, message: str
) -> None:
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    out = mansoc("mesh", str(path), cache=cache_dir)
    line = refused(out)
    assert out.stdout == ""
    assert str(path) in line
    assert message in line


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("run", "fig4_single_contact.yaml", "--time-scale", "0", "--out", "out"), "--time-scale"),
        (("proxy", "arm", "--connect", "tcp/127.0.0.1:9", "--time-scale", "50"), "--time-scale"),
        (
            (
                "proxy",
                "hand",
                "--connect",
                "tcp/127.0.0.1:9",
                "--sim",
                "mujoco",
                "--time-scale",
                "2",
            ),
            "MuJoCo runs in real time",
        ),
    ],
)
def test_a_bad_time_scale_exits_2_with_one_line(
    cache_dir: Path, tmp_path: Path, args: tuple[str, ...], message: str
) -> None:
    where = {"fig4_single_contact.yaml": str(CONFIGS / "fig4_single_contact.yaml")}
    where["out"] = str(tmp_path / "out")
    assert message in refused(mansoc(*(where.get(a, a) for a in args), cache=cache_dir))
    assert not (tmp_path / "out").exists()
