"""The secure bus's cost and the runtime under load.

Secure round trip: a ``status`` command to the real hand proxy process over mutual TLS, with
access control on both sessions, against the same command over plain TCP to another hand proxy
— interleaved, in the same run (target ≤ 1.3×). Under load: ``hold`` on the embedded proxies as
``mansoc run`` runs it, with 20 monitors subscribed to ``mansoc/run/**`` and a client flooding
the command keys with garbage at 10,000 queries/s for the whole run (:class:`BusLoad`, in this
process: another process than the run's), against the same run without load; pairs
interleaved. The control loop's period is the time between ``/bb/actuation`` entries in the
run's MCAP; the hand proxy's is the time between its state samples there (target: p99 within 2×
of the unloaded run's).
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

from benchmarks.common import Figure, ms, timed
from benchmarks.io_bench import wait_for
from mansoc.io.bus import BusConfig, free_port, open_session, request_json
from mansoc.io.hardware import spawn_proxies, stop_processes
from mansoc.io.keys import init_keys
from mansoc.io.load import BusLoad
from mansoc.io.replay import read_run
from mansoc.io.secure import SecureIdentity

__all__ = ["bus_under_load", "secure_round_trip"]


def _p99(xs: list[float]) -> float:
    return statistics.quantiles(xs, n=100)[98]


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
        procs = [
            *spawn_proxies(plain.listen[0], "plain", Path(tmp), devices=("hand",)),
        ]
        (Path(tmp) / "s").mkdir()
        procs += spawn_proxies(
            secure.listen[0], "secure", Path(tmp) / "s", devices=("hand",), secure=keys
        )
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


def _hold(root: Path, tmp: Path, steps: int, loaded: bool) -> tuple[list[float], list[float], str]:
    """One hold run (a ``mansoc run`` process): the control loop's periods, the hand state's
    periods, and what the load did."""
    cfg = yaml.safe_load((root / "configs" / "hold.yaml").read_text())
    cfg["hardware"] = "embedded"
    cfg["actuation"]["steps"] = steps
    config = tmp / "hold.yaml"
    config.write_text(yaml.safe_dump(cfg))
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp / ("loaded" if loaded else "quiet")
    run = subprocess.Popen(
        [sys.executable, "-m", "mansoc.cli", "run", str(config), "--out", str(out), "-q",
         "--no-figure", "--listen", ep],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    load = BusLoad(ep, monitors=20, rate_hz=10_000) if loaded else None
    said = "-"
    try:
        if load is not None:
            load.start(timeout=60)
        _, stderr = run.communicate(timeout=600)
    finally:
        if load is not None:
            c = load.stop()
            said = f"{c.rate_hz:.0f} garbage/s, {c.accepted} accepted, {c.samples} samples"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed", (summary.get("reason"), stderr)
    log = read_run(out / "run.mcap")

    def periods(topic: str) -> list[float]:
        stamps = [m.log_time_ns for m in log.topic(topic)]
        return [(b - a) / 1e9 for a, b in itertools.pairwise(stamps)]

    return periods("/bb/actuation"), periods("/hw/hand/state"), said


def bus_under_load(root: Path, steps: int = 2000, pairs: int = 2) -> list[Figure]:
    loop = {False: [], True: []}  # type: dict[bool, list[float]]
    state = {False: [], True: []}  # type: dict[bool, list[float]]
    said = "-"
    for _ in range(pairs):
        for loaded in (False, True):
            with tempfile.TemporaryDirectory() as tmp:
                a, b, told = _hold(root, Path(tmp), steps, loaded)
            loop[loaded].append(_p99(a))
            state[loaded].append(_p99(b))
            said = told if loaded else said
    figures = []
    for what, p99s in (("hold's control loop", loop), ("hand proxy state stream", state)):
        quiet, busy = statistics.median(p99s[False]), statistics.median(p99s[True])
        figures.append(
            Figure(
                "secure bus",
                f"{what}: p99 period under 20 monitors + a 10k/s garbage flood ({said})",
                f"{1e3 * busy:.3g} ms",
                f"no load {1e3 * quiet:.3g} ms",
                f"{busy / quiet:.2f}x",
                "<= 2x no load",
                busy <= 2 * quiet,
            )
        )
    return figures
