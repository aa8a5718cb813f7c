"""The secure bus's cost and the runtime under load.

Secure round trip: a ``status`` command to the real hand proxy process over mutual TLS, with
access control on both sessions, against the same command over plain TCP to another hand proxy
— interleaved, in the same run (target ≤ 1.3×). Under load: ``hold`` on the embedded proxies as
``mansoc run`` runs it, with 20 monitors subscribed to ``mansoc/run/**`` and a client flooding
the command keys with garbage at 10,000 queries/s for the whole run (``python -m
mansoc.io.load``: a process of its own, at nice 19 for the target — the load stands for
monitors and a flooder on other machines, and what is measured is what their traffic costs the
run's sessions — and at the run's own priority for the record), against the same run without
load; rounds interleaved. The control loop's period is the time between ``/bb/actuation``
entries in the run's MCAP; the hand proxy's is the time between its state samples there
(target: p99 within 2× of the unloaded run's).
"""

from __future__ import annotations

import itertools
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from benchmarks.common import Figure, ms, p99, timed
from benchmarks.io_bench import wait_for
from mansoc.io.bus import BusConfig, free_port, open_session, request_json
from mansoc.io.hardware import spawn_proxies, stop_processes
from mansoc.io.keys import init_keys
from mansoc.io.replay import read_run
from mansoc.io.secure import SecureIdentity

__all__ = ["LOAD_NICENESS", "bus_under_load", "secure_round_trip"]

LOAD_NICENESS = 19


def secure_round_trip(n: int = 500) -> list[Figure]:
    with tempfile.TemporaryDirectory() as tmp:
        keys = Path(tmp) / "keys"
        init_keys(keys)
        plain = BusConfig.loopback(prefix="plain")
        secure = BusConfig(
            listen=(f"tcp/127.0.0.1:{free_port()}",),
            prefix="secure",
            secure=SecureIdentity.load(keys, "runtime"),
        )
        sessions = [open_session(plain), open_session(secure)]
        logs = (Path(tmp) / "plain", Path(tmp) / "secure")  # each its own proxy-hand.log
        for log in logs:
            log.mkdir()
        procs = [
            *spawn_proxies(plain.listen[0], "plain", logs[0], devices=("hand",)),
            *spawn_proxies(secure.listen[0], "secure", logs[1], devices=("hand",), secure=keys),
        ]
        try:
            wait_for(sessions[0], "plain/hw/hand/cmd")
            wait_for(sessions[1], "secure/hw/hand/cmd")
            tcp: list[float] = []
            tls: list[float] = []
            for _ in range(n):  # interleaved, so both see the same machine
                tcp += timed(
                    lambda: request_json(sessions[0], "plain/hw/hand/cmd", {"op": "status"}), 1
                )
                tls += timed(
                    lambda: request_json(sessions[1], "secure/hw/hand/cmd", {"op": "status"}), 1
                )
        finally:
            stop_processes(procs)
            for s in sessions:
                s.close()
    ratio = statistics.median(tls) / statistics.median(tcp)
    return [
        Figure(
            "secure bus",
            "hand proxy status command over mutual TLS + access control, round trip",
            ms(tls),
            f"plain TCP {ms(tcp)}",
            f"{ratio:.2f}x",
            "<= 1.3x plain",
            ratio <= 1.3,
        )
    ]


def _hold(
    root: Path, tmp: Path, steps: int, niceness: int | None
) -> tuple[list[float], list[float], str]:
    """One hold run (a ``mansoc run`` process): the control loop's periods, the hand state's
    periods, and what the load did (``niceness``: the load's process's; None: no load)."""
    cfg = yaml.safe_load((root / "configs" / "hold.yaml").read_text())
    cfg["hardware"] = "embedded"
    cfg["actuation"]["steps"] = steps
    config = tmp / "hold.yaml"
    config.write_text(yaml.safe_dump(cfg))
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp / ("quiet" if niceness is None else f"loaded-{niceness}")
    run = subprocess.Popen(
        [sys.executable, "-m", "mansoc.cli", "run", str(config), "--out", str(out), "-q",
         "--no-figure", "--listen", ep],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    load = None
    if niceness is not None:  # a process of its own (module doc)
        load = subprocess.Popen(
            ["nice", "-n", str(niceness), sys.executable, "-m", "mansoc.io.load", ep],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        )  # fmt: skip
    said = "-"
    try:
        _, stderr = run.communicate(timeout=600)
    finally:
        if load is not None:
            out_text, _ = load.communicate("", timeout=60)
            c = json.loads(out_text.strip().splitlines()[-1])
            said = f"{c['rate_hz']:.0f} garbage/s, {c['accepted']} accepted, {c['samples']} samples"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed", (summary.get("reason"), stderr)
    log = read_run(out / "run.mcap")

    def periods(topic: str) -> list[float]:
        stamps = [m.log_time_ns for m in log.topic(topic)]
        return [(b - a) / 1e9 for a, b in itertools.pairwise(stamps)]

    return periods("/bb/actuation"), periods("/hw/hand/state"), said


def bus_under_load(root: Path, steps: int = 2000, pairs: int = 2) -> list[Figure]:
    """Each round: the run without load, with the load at the lowest priority (the target's
    case: the load stands for monitors and a flooder on other machines, so what is measured is
    what its traffic costs the run's own sessions), and with the load at the run's priority
    (the two sharing this machine's cores: no target, for the record)."""
    cases: tuple[int | None, ...] = (None, LOAD_NICENESS, 0)
    loop: dict[int | None, list[float]] = {c: [] for c in cases}
    state: dict[int | None, list[float]] = {c: [] for c in cases}
    said: dict[int | None, str] = {}
    for _ in range(pairs):
        for case in cases:
            with tempfile.TemporaryDirectory() as tmp:
                a, b, told = _hold(root, Path(tmp), steps, case)
            loop[case].append(p99(a))
            state[case].append(p99(b))
            said[case] = told
    figures = []
    for what, p99s in (("hold's control loop", loop), ("hand proxy state stream", state)):
        quiet = statistics.median(p99s[None])
        for case, how in ((LOAD_NICENESS, "the load niced"), (0, "the load at the run's priority")):
            busy = statistics.median(p99s[case])
            targeted = case == LOAD_NICENESS
            figures.append(
                Figure(
                    "secure bus",
                    f"{what}: p99 period under 20 monitors + a 10k/s garbage flood, {how}"
                    f" ({said[case]})",
                    f"{1e3 * busy:.3g} ms",
                    f"no load {1e3 * quiet:.3g} ms",
                    f"{busy / quiet:.2f}x",
                    "<= 2x no load" if targeted else "-",
                    busy <= 2 * quiet if targeted else None,
                )
            )
    return figures
