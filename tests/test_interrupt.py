"""SIGINT and SIGTERM stop a run cleanly (the installed ``mansoc`` in a subprocess, real proxies):
exit 130, ``summary.json`` says ``interrupted``, the MCAP is complete and replays as
interrupted, one line on stderr says where the files are, no traceback, no process left."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

from mansoc.io.replay import read_run, story
from tests.conftest import CONFIGS
from tests.io.processes import mansoc_run, proxies_of


def _started(out: Path, timeout: float = 60.0) -> None:
    """Wait until the run is under way: its MCAP holds the first agent statuses."""
    mcap = out / "run.mcap"
    deadline = time.monotonic() + timeout
    while not (mcap.exists() and mcap.stat().st_size > 20_000):
        assert time.monotonic() < deadline, "the run never started"
        time.sleep(0.05)


def _interrupted(out: Path, proc: subprocess.Popen[str], sig: signal.Signals) -> dict[str, object]:
    t0 = time.monotonic()
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=30)
    assert time.monotonic() - t0 < 5.0
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr, stderr
    assert "never retrieved" not in stderr, stderr
    assert stderr.strip().splitlines() == [
        f"mansoc: interrupted by {sig.name}: the files are in {out}"
    ]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["reason"] == f"interrupted by {sig.name}"
    log = read_run(out / "run.mcap")
    assert log.complete
    assert story(log)["status"] == "interrupted"
    return summary


@pytest.mark.slow
def test_sigint_during_an_embedded_hold(cache_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "hold"
    proc = mansoc_run(CONFIGS / "hold.yaml", out, "--hardware", "embedded", cache=cache_dir)
    _started(out)
    summary = _interrupted(out, proc, signal.SIGINT)
    endpoint = summary["hardware"]["endpoints"][0]  # type: ignore[index]
    port = int(str(endpoint).rsplit(":", 1)[1])
    deadline = time.monotonic() + 5
    while proxies_of(port):
        assert time.monotonic() < deadline, f"proxies left running: {proxies_of(port)}"
        time.sleep(0.1)


def test_sigterm_during_actuation(cache_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "rotate"
    proc = mansoc_run(CONFIGS / "rotate.yaml", out, cache=cache_dir)
    _started(out)
    time.sleep(0.5)
    summary = _interrupted(out, proc, signal.SIGTERM)
    assert summary["actuation"] is not None


def _no_proxies_of(proc: subprocess.Popen[str]) -> None:
    """No proxy that run ``proc`` started is left (each was given its pid)."""
    deadline = time.monotonic() + 5
    while True:
        found = subprocess.run(
            ["pgrep", "-f", f"mansoc.cli proxy .*--parent-pid {proc.pid}"],
            capture_output=True,
            text=True,
            check=False,
        ).stdout.split()
        if not found:
            return
        assert time.monotonic() < deadline, f"proxies left running: {found}"
        time.sleep(0.1)


@pytest.mark.parametrize("at", [0.5, 2.0])
@pytest.mark.parametrize("config", ["rotate", "fig10_four_fingers"])
def test_sigint_early_in_an_embedded_run(
    cache_dir: Path, tmp_path: Path, config: str, at: float
) -> None:
    """At 0.5 s Python is still importing, at 2 s the run is loading or starting its proxies:
    the request is kept until the run can act on it, and the run stops before it begins."""
    out = tmp_path / config
    proc = mansoc_run(CONFIGS / f"{config}.yaml", out, "--hardware", "embedded", cache=cache_dir)
    time.sleep(at)
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines() == [f"mansoc: interrupted by SIGINT: the files are in {out}"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["iterations"] == 0  # stopped before it began
    assert summary["actuation"] is None or not summary["actuation"]["steps"]
    log = read_run(out / "run.mcap")
    assert log.complete
    assert story(log)["status"] == "interrupted"
    _no_proxies_of(proc)


def test_sigint_during_actuation_of_an_embedded_rotate(cache_dir: Path, tmp_path: Path) -> None:
    """Watched on the bus, the run is stopped at its first actuation step."""
    import threading

    from mansoc.io.bus import BusConfig, free_port, open_session

    out = tmp_path / "rotate"
    ep = f"tcp/127.0.0.1:{free_port()}"
    proc = mansoc_run(
        CONFIGS / "rotate.yaml", out, "--hardware", "embedded", "--listen", ep, cache=cache_dir
    )
    acting = threading.Event()
    deadline = time.monotonic() + 60
    while True:  # a session that has met the run (its liveliness token answers)
        watcher = open_session(BusConfig(connect=(ep,)))
        if any(r.ok is not None for r in watcher.liveliness().get("mansoc/run/*/alive", timeout=1)):
            break
        watcher.close()
        assert time.monotonic() < deadline, "the run never came up"
        time.sleep(0.1)
    sub = watcher.declare_subscriber("mansoc/run/*/bb/actuation", lambda _s: acting.set())
    try:
        assert acting.wait(90), "actuation never began"
        summary = _interrupted(out, proc, signal.SIGINT)
    finally:
        sub.undeclare()
        watcher.close()
    assert summary["actuation"]["steps"] >= 1
    _no_proxies_of(proc)
