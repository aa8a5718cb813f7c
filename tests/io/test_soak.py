"""Soak: 50 consecutive runs of fig9 with embedded proxies in this one process.

Counted before (after one warm-up run: zenoh starts its runtime with the first session and
keeps it) and after: file handles (sockets among them: a zenoh session left open keeps its
listening socket), Python threads, child processes — none may change; the interpreter's OS
threads may not grow; zenoh's own pool threads, which come and go with load, must not grow with the number of
runs (once idle, no more than after the warm-up). Every run must converge and execute, and no
listener may be left on the runs' ports. The proxies move sixteen times faster than real time
(``time_scale``): what is counted is what a run leaves behind, not how long its arm takes.
"""

from __future__ import annotations

import os
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

from mansoc import experiment
from tests.conftest import CONFIGS

RUNS = 50

pytestmark = [pytest.mark.usefixtures("workspace"), pytest.mark.slow]


def _counts() -> dict[str, int]:
    fds = []
    for f in os.listdir("/proc/self/fd"):
        try:
            fds.append(os.readlink(f"/proc/self/fd/{f}"))
        except OSError:
            continue  # the listing's own handle
    children = subprocess.run(
        ["pgrep", "-P", str(os.getpid())], capture_output=True, text=True, check=False
    ).stdout.split()
    names = []
    for t in os.listdir("/proc/self/task"):
        try:
            names.append(Path(f"/proc/self/task/{t}/comm").read_text().strip())
        except OSError:
            continue  # ended meanwhile
    return {
        "file handles": len(fds),
        "sockets": sum(1 for t in fds if t.startswith("socket:")),
        "OS threads of the interpreter": sum(1 for n in names if n == "python"),
        "Python threads": threading.active_count(),
        "child processes": len(children),
    }


def _pool_threads() -> int:
    """Threads of zenoh's runtime pools (net-*, rx-*, acc-*, ...): they grow on demand and
    shrink when idle, so they are bounded, not constant."""
    count = 0
    for t in os.listdir("/proc/self/task"):
        try:
            count += Path(f"/proc/self/task/{t}/comm").read_text().strip() != "python"
        except OSError:
            continue
    return count


def _port_free(endpoint: str) -> bool:
    port = int(endpoint.rsplit(":", 1)[1])
    with socket.socket() as s:
        # Closed connections linger in TIME_WAIT; what must be gone is any listener.
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def test_fifty_runs_leak_nothing(tmp_path: Path) -> None:
    exp = experiment.load(CONFIGS / "fig9_two_fingers_3d.yaml", progress=False)
    options = experiment.RunOptions(hardware="embedded", figure=False, time_scale=16.0)

    def once(k: int) -> dict[str, object]:
        r = experiment.run(exp, tmp_path / f"run{k}", options)
        assert r.summary["status"] == "converged", r.summary["reason"]
        assert r.summary["hardware"]["execution"]["ok"]
        assert r.summary["hardware"]["proxy_args"]["arm"] == ["--time-scale", "16.0"]
        return r.summary

    once(0)  # warm-up
    before = _counts()
    pool_before = _pool_threads()
    endpoints = []
    pools = []
    for k in range(1, RUNS + 1):
        summary = once(k)
        endpoints += summary["hardware"]["endpoints"]
        pools.append(_pool_threads())
    after = _counts()
    # Threads the interpreter started before the runs may idle out meanwhile (fewer is no
    # leak); every other count must come back exactly.
    key = "OS threads of the interpreter"
    assert after[key] <= before[key], f"before {before}, after {after}"
    assert {k: v for k, v in after.items() if k != key} == {
        k: v for k, v in before.items() if k != key
    }, f"before {before}, after {after}"
    # Pool threads idle out after ten seconds: within twenty, no more may be left than after the
    # warm-up run (a leaked session would keep its own).
    deadline = time.monotonic() + 20
    while _pool_threads() > pool_before and time.monotonic() < deadline:
        time.sleep(0.5)
    assert _pool_threads() <= pool_before, (pool_before, pools)
    assert len(endpoints) == RUNS
    assert all(_port_free(ep) for ep in endpoints)
