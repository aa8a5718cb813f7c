"""The catalogue sweep end to end: real worker processes, a real Parquet table — every row
written once, a re-run resuming, a killed worker's chunk retried, Ctrl-C keeping what is
finished, a bad sweep refused with one line and nothing written."""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from mansoc import experiment
from mansoc.domain.catalogue import approach_sphere, roll_angles
from mansoc.errors import ConfigError
from mansoc.experiment.catalogue import Sweep, condition_approach
from mansoc.experiment.cluster import local_token
from mansoc.io.table import SCHEMA, CatalogueTable
from tests.conftest import CONFIGS
from tests.test_cli import mansoc, refused

FIG10 = CONFIGS / "fig10_four_fingers.yaml"
COLUMNS = (
    "approach_x",
    "approach_y",
    "approach_z",
    "roll_deg",
    "status",
    "iterations",
    "error_initial",
    "error_final",
    "task_scale_final",
    "integrated_error",
    "arm_reaches",
    "wall_s",
)


def _rows(out: Path) -> list[dict[str, object]]:
    return pq.read_table(out / "catalogue.parquet").to_pylist()


def test_a_sweep_writes_every_row_once_and_resumes(tmp_path: Path, cache_dir: Path) -> None:
    out = tmp_path / "cat"
    run = mansoc("catalogue", str(FIG10), "--out", str(out), "--level", "0", "--rolls", "2",
                 "--workers", "2", "-q", cache=cache_dir)  # fmt: skip
    assert run.returncode == 0, run.stderr
    rows = _rows(out)
    assert [r["index"] for r in rows] == list(range(24))
    assert set(COLUMNS) <= set(rows[0])
    directions, _ = approach_sphere(0)
    for r in rows:
        a, k = divmod(int(r["index"]), 2)
        assert (r["approach_x"], r["approach_y"], r["approach_z"]) == tuple(directions[a])
        assert r["roll_deg"] == pytest.approx(math.degrees(float(roll_angles(2)[k])))
        assert r["status"] in ("converged", "iteration_limit", "satisfied", "blocked")
        if r["status"] == "blocked":
            assert r["error_final"] is None
        else:
            assert r["error_final"] <= r["error_initial"] + 1e-12
            assert r["integrated_error"] >= 0.0
            assert r["arm_reaches"] in (True, False)
    # A row is the conditioning's own: the same in this process as in the pool's workers.
    exp = experiment.load(FIG10, progress=False)
    for r in rows[:6]:
        a, k = divmod(int(r["index"]), 2)
        here = condition_approach(exp, directions[a], float(roll_angles(2)[k]), int(r["index"]), 2)
        for key in ("status", "iterations", "error_final", "integrated_error", "sites_final"):
            assert here.get(key) == r[key], key
    # A re-run adds nothing; with parts lost, it adds exactly those rows.
    again = mansoc("catalogue", str(FIG10), "--out", str(out), "--level", "0", "--rolls", "2",
                   "--workers", "1", cache=cache_dir)  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert "0 added" in again.stdout
    parts = sorted((out / "parts" / "catalogue").glob("part-*.parquet"))
    lost = pq.read_table(parts[1])["index"].to_pylist()
    parts[1].unlink()
    third = mansoc("catalogue", str(FIG10), "--out", str(out), "--level", "0", "--rolls", "2",
                   "--workers", "1", cache=cache_dir)  # fmt: skip
    assert f"{len(lost)} added" in third.stdout
    assert [r["index"] for r in _rows(out)] == list(range(24))
    shown = mansoc("catalogue", "show", str(out), "--top", "3", cache=cache_dir)
    assert shown.returncode == 0, shown.stderr
    assert "the best 3 of 24" in shown.stdout
    plotted = mansoc("catalogue", "plot", str(out), cache=cache_dir)
    assert plotted.returncode == 0, plotted.stderr
    assert plotted.stdout.split() == [str(out / "sphere.png"), str(out / "sphere.mcap")]
    with (out / "sphere.mcap").open("rb") as fh:  # the sphere as Foxglove decodes it
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        scenes = [d for *_, d in reader.iter_decoded_messages(topics=["/catalogue/sphere"])]
    (entity,) = scenes[0].entities
    assert len(entity.triangles[0].points) == len(entity.triangles[0].colors) == 3 * 20
    assert len(entity.arrows) == 5
    # An experiment started from the catalogue starts as its best row did, and ends as it did.
    best = min(
        (r for r in _rows(out) if r["status"] != "blocked"),
        key=lambda r: (r["error_final"], r["integrated_error"], r["iterations"], r["index"]),
    )
    cfg = yaml.safe_load(FIG10.read_text())
    cfg.update(start={"catalogue": str(out)}, hardware="none")
    path = tmp_path / "from_catalogue.yaml"
    path.write_text(yaml.safe_dump(cfg))
    started = experiment.load(path, progress=False)
    assert started.hand_frame is not None
    np.testing.assert_array_equal(
        [*started.hand_frame.translation, *started.hand_frame.quaternion_xyzw], best["hand_start"]
    )
    outcome, cs = experiment.condition(started)
    assert (outcome.status, outcome.iterations) == (best["status"], best["iterations"])
    assert cs.evaluate(started.task).error == best["error_final"]
    cfg["object"]["radius"] = 0.06  # another object: no catalogue of it here
    path.write_text(yaml.safe_dump(cfg))
    assert "no catalogue of this object" in refused(mansoc("evaluate", str(path), cache=cache_dir))


def test_another_sweep_into_the_same_directory_is_refused(tmp_path: Path, cache_dir: Path) -> None:
    spec = Sweep(FIG10, 0, 2)
    CatalogueTable(tmp_path, spec.manifest())
    with pytest.raises(ConfigError, match="another sweep"):
        CatalogueTable(tmp_path, Sweep(FIG10, 1, 2).manifest())
    line = refused(mansoc("catalogue", str(FIG10), "--out", str(tmp_path), "--level", "1",
                          "-q", cache=cache_dir))  # fmt: skip
    assert "another sweep" in line
    assert "level" in line


def test_the_table_is_sorted_typed_and_a_row_once(tmp_path: Path) -> None:
    table = CatalogueTable(tmp_path, {"level": 0})
    base = {"approach_index": 0, "roll_index": 0, "status": "blocked", "iterations": 0}
    table.add([{**base, "index": 5}, {**base, "index": 2}])
    table.add([{**base, "index": 0}, {**base, "index": 2}])  # a retried row, written twice
    whole = pq.read_table(tmp_path / "catalogue.parquet")
    assert whole.schema.equals(SCHEMA)
    assert whole["index"].to_pylist() == [0, 2, 5]
    assert table.done() == {0, 2, 5}
    assert not list(tmp_path.rglob("*.tmp"))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda c: [c.pop("hand"), *(k.pop("finger") for k in c["contacts"])], "places a hand"),
        (lambda c: c["contacts"][0].pop("finger"), "finger"),
    ],
    ids=["no-hand", "contact-without-finger"],
)
def test_a_sweep_that_cannot_be_is_refused_and_writes_nothing(
    tmp_path: Path, cache_dir: Path, edit: object, message: str
) -> None:
    cfg = yaml.safe_load(FIG10.read_text())
    edit(cfg)  # type: ignore[operator]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "cat"
    line = refused(mansoc("catalogue", str(path), "--out", str(out), "-q", cache=cache_dir))
    assert message in line
    assert not out.exists()


def _workers(pid: int) -> list[int]:
    """The pool's worker processes among ``pid``'s children."""
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True, check=False)
    found = []
    for child in out.stdout.split():
        try:
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmdline:
            found.append(int(child))
    return found


def _start(out: Path, cache: Path, *args: str) -> subprocess.Popen[str]:
    env = {**os.environ, "MANSOC_CACHE_DIR": str(cache)}
    return subprocess.Popen(
        [sys.executable, "-m", "mansoc.cli", "catalogue", str(FIG10), "--out", str(out),
         "--workers", "2", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip


def _wait_for_rows(out: Path, proc: subprocess.Popen[str], deadline: float) -> None:
    while time.monotonic() < deadline and proc.poll() is None:
        if list((out / "parts").rglob("part-*.parquet")):
            return
        time.sleep(0.05)
    raise AssertionError("no row was written in time")


@pytest.mark.slow
def test_a_killed_worker_loses_no_row(tmp_path: Path, cache_dir: Path) -> None:
    out = tmp_path / "cat"
    proc = _start(out, cache_dir, "--level", "1", "--rolls", "2", "-q")
    _wait_for_rows(out, proc, time.monotonic() + 60)
    victims = _workers(proc.pid)
    assert victims, "no worker to kill"
    os.kill(victims[0], signal.SIGKILL)
    _stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    rows = _rows(out)
    assert [r["index"] for r in rows] == list(range(84))
    assert all(r["status"] != "failed" for r in rows)
    summary = mansoc("catalogue", str(FIG10), "--out", str(out), "--level", "1", "--rolls",
                     "2", cache=cache_dir)  # fmt: skip
    assert "84 rows" in summary.stdout
    assert "0 added" in summary.stdout


@pytest.mark.slow
def test_ctrl_c_keeps_every_finished_row(tmp_path: Path, cache_dir: Path) -> None:
    out = tmp_path / "cat"
    proc = _start(out, cache_dir, "--level", "1", "--rolls", "4", "-q")
    _wait_for_rows(out, proc, time.monotonic() + 60)  # a part written, maybe not the table yet
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    rows = _rows(out)
    assert 0 < len(rows) < 168
    indices = [int(r["index"]) for r in rows]
    assert indices == sorted(set(indices))
    assert all(r["status"] != "failed" for r in rows)
    assert np.isfinite([r["wall_s"] for r in rows]).all()


def test_fig4s_basin_map_leads_the_upper_half_to_plus_y(tmp_path: Path, cache_dir: Path) -> None:
    """Released anywhere on the upper half (0° to 180°, any height), fig4's contact ends at
    +y with the least error 29/3; from 210° to 330° it ends at one of the lower stationary
    sites — 225° or 315° (error 10.5), or stays at 270° (32/3), the one between them; in
    between, the height decides (docs/catalogue.md)."""
    out = tmp_path / "basins"
    run = mansoc("catalogue", str(CONFIGS / "fig4_single_contact.yaml"), "--out", str(out),
                 "--basins", "--grid", "24", "3", "--workers", "2", "-q", cache=cache_dir)  # fmt: skip
    assert run.returncode == 0, run.stderr
    rows = pq.read_table(out / "basins.parquet").to_pylist()
    assert len(rows) == 72
    assert {round(r["v_start"], 4) for r in rows} == {-0.1016, 0.0, 0.1016}  # ±2ρ
    for r in rows:
        assert r["status"] == "converged"
        assert r["v_end"] == pytest.approx(0.0, abs=1e-4)  # 0.1 mm: the height is a plateau too
        u0, u1 = r["u_start_deg"], r["u_end_deg"]
        lower = 225.0 if u0 < 270.0 - 1e-9 else 315.0 if u0 > 270.0 + 1e-9 else 270.0
        if u0 <= 180.0 + 1e-9:
            ends = {90.0: 29 / 3}
        elif 210.0 - 1e-9 <= u0 <= 330.0 + 1e-9:
            ends = {lower: 32 / 3 if lower == 270.0 else 10.5}
        else:  # within 15° below the horizontal: the basins' border, which height decides
            ends = {90.0: 29 / 3, lower: 10.5}
        site = min(ends, key=lambda u: abs(u - u1))
        assert u1 == pytest.approx(site, abs=0.5), (u0, r["v_start"])
        assert r["error_final"] == pytest.approx(ends[site], abs=1e-3)
    plotted = mansoc("catalogue", "plot", str(out), cache=cache_dir)
    assert plotted.returncode == 0, plotted.stderr
    assert (out / "basins.png").stat().st_size > 10_000


def test_a_basin_map_needs_one_free_contact_on_an_analytic_surface(
    tmp_path: Path, cache_dir: Path
) -> None:
    line = refused(mansoc("catalogue", str(FIG10), "--out", str(tmp_path / "b"), "--basins",
                          "-q", cache=cache_dir))  # fmt: skip
    assert "releases one contact" in line
    assert "4 free" in line
    line = refused(mansoc("catalogue", str(CONFIGS / "mesh_cylinder.yaml"), "--out",
                          str(tmp_path / "m"), "--basins", "-q", cache=cache_dir))  # fmt: skip
    assert "a mesh has none" in line
    assert not (tmp_path / "b").exists()
    assert not (tmp_path / "m").exists()


@pytest.fixture
def ray_cluster(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """A local Ray cluster of two CPUs, started as a user would (``ray start --head``), with
    token authentication where Ray has it (by default for local clusters since 2.6x): a token
    of the test's own, which the head and every client (the mansoc processes) read from
    ``RAY_AUTH_TOKEN_PATH``."""
    ray = str(Path(sys.executable).parent / "ray")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    token = local_token(tmp_path / "ray-home")
    if token is not None:
        monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(token))
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    started = subprocess.run(
        [ray, "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false",
         "--disable-usage-stats"],
        capture_output=True, text=True, env=env, timeout=120, check=False,
    )  # fmt: skip
    assert started.returncode == 0, started.stderr
    try:
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([ray, "stop", "--force"], capture_output=True, env=env, timeout=60)


@pytest.mark.slow
def test_the_same_sweep_on_a_ray_cluster_gives_the_pools_rows(
    tmp_path: Path, cache_dir: Path, ray_cluster: str
) -> None:
    args = ("--level", "0", "--rolls", "2", "-q")
    on_ray = mansoc("catalogue", str(FIG10), "--out", str(tmp_path / "ray"), "--ray",
                    ray_cluster, *args, cache=cache_dir)  # fmt: skip
    assert on_ray.returncode == 0, on_ray.stderr
    pooled = mansoc("catalogue", str(FIG10), "--out", str(tmp_path / "pool"), "--workers", "2",
                    *args, cache=cache_dir)  # fmt: skip
    assert pooled.returncode == 0, pooled.stderr
    a, b = _rows(tmp_path / "ray"), _rows(tmp_path / "pool")
    assert len(a) == len(b) == 24
    for x, y in zip(a, b, strict=True):
        assert {k: v for k, v in x.items() if k != "wall_s"} == {
            k: v for k, v in y.items() if k != "wall_s"
        }
