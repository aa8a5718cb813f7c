"""Every user mistake on the command line is one line on stderr and exit code 2, before any
work starts, with nothing left behind (the installed ``mansoc`` in a subprocess)."""

from __future__ import annotations

import socket
import subprocess
from pathlib import Path

import pytest

from tests.conftest import CONFIGS
from tests.test_cli import mansoc

FIG4 = str(CONFIGS / "fig4_single_contact.yaml")
UNWRITABLE = Path("/proc")  # a pseudo file system: no file can be made in it, not even by root


def _one_line(out: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert "Traceback" not in out.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.fixture(scope="module")
def a_run(tmp_path_factory: pytest.TempPathFactory, cache_dir: Path) -> Path:
    out = tmp_path_factory.mktemp("run") / "fig4"
    done = mansoc("run", FIG4, "--out", str(out), "-q", "--no-figure", cache=cache_dir)
    assert done.returncode == 0, done.stderr
    return out / "run.mcap"


def test_run_into_a_file_or_below_one(cache_dir: Path, tmp_path: Path) -> None:
    afile = tmp_path / "notes.txt"
    afile.write_text("mine\n")
    _one_line(mansoc("run", FIG4, "--out", str(afile), "-q", cache=cache_dir), "--out", "not a")
    _one_line(
        mansoc("run", FIG4, "--out", str(afile / "x"), "-q", cache=cache_dir), "not a directory"
    )
    assert afile.read_text() == "mine\n"


@pytest.mark.skipif(not UNWRITABLE.is_dir(), reason="no /proc")
def test_outputs_that_cannot_be_written(cache_dir: Path, a_run: Path) -> None:
    _one_line(mansoc("run", FIG4, "--out", str(UNWRITABLE / "r"), cache=cache_dir), "cannot write")
    _one_line(
        mansoc("plot", str(a_run), "-o", str(UNWRITABLE / "x.png"), cache=cache_dir),
        "cannot write",
    )
    _one_line(
        mansoc(
            "replay", "--recover", str(a_run), "-o", str(UNWRITABLE / "f.mcap"), cache=cache_dir
        ),
        "cannot write",
    )


def test_plot_into_a_directory_or_below_a_file(cache_dir: Path, a_run: Path) -> None:
    _one_line(mansoc("plot", str(a_run), "-o", str(a_run.parent), cache=cache_dir), "directory")
    _one_line(
        mansoc("plot", str(a_run), "-o", str(a_run / "x.png"), cache=cache_dir),
        "not a directory",
    )


@pytest.mark.parametrize(
    ("endpoint", "needle"),
    [
        ("tcp/127.0.0.1:99999", "port from 1 to 65535"),
        ("tcp127.0.0.1:7447", "not an endpoint"),
        ("smoke/127.0.0.1:7447", "unknown protocol"),
        ("tcp/127.0.0.1", "host:port"),
    ],
)
def test_bad_endpoints(cache_dir: Path, tmp_path: Path, endpoint: str, needle: str) -> None:
    out = tmp_path / "never"
    _one_line(mansoc("run", FIG4, "--listen", endpoint, "--out", str(out), cache=cache_dir), needle)
    assert not out.exists()
    _one_line(mansoc("monitor", "--connect", endpoint, cache=cache_dir), needle)
    _one_line(mansoc("proxy", "arm", "--listen", endpoint, cache=cache_dir), needle)


def test_a_busy_port(cache_dir: Path, tmp_path: Path) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        out = tmp_path / "never"
        done = mansoc(
            "run", FIG4, "--listen", f"tcp/127.0.0.1:{port}", "--out", str(out), cache=cache_dir
        )
        _one_line(done, "in use", str(port))
        assert not out.exists()


def _config(tmp_path: Path, text: str) -> str:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        (
            "name: x\nobject: {shape: cylinder, radius: 1.0e+300, friction: 0.5}\n"
            "contacts:\n  - {name: c1, start: {u_deg: 20}}\n",
            ("object.radius", "less than or equal to 10"),
        ),
        (
            "name: x\nobject: {shape: sphere, radius: 0.05, friction: 0.5}\n"
            "conditioning: {max_iterations: 1000000000000}\n"
            "contacts:\n  - {name: c1, start: {u_deg: 20}}\n",
            ("conditioning.max_iterations",),
        ),
        (
            "name: x\nobjekt: {shape: cylinder, radius: 0.05, friction: 0.5}\n"
            "contacts:\n  - {name: c1, start: {u_deg: 20}}\n",
            ("objekt: unknown key", "object: required key is missing"),
        ),
        (
            "name: x\nobject: {shape: cylinder, radius: 0.05, friction: 0.5}\n"
            "hand: {model: hands/nowhere.yaml, frame: {position: [0, 0, 0.1]}}\n"
            "contacts:\n  - {name: c1, start: {u_deg: 20}, finger: index}\n",
            ("hand.model", "no hand model file"),
        ),
    ],
)
def test_config_mistakes_name_the_field(
    cache_dir: Path, tmp_path: Path, text: str, needles: tuple[str, ...]
) -> None:
    _one_line(mansoc("validate", _config(tmp_path, text), cache=cache_dir), *needles)
