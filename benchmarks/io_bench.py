"""The bus and the recorder.

Bus: a ``status`` command to the real hand proxy process over zenoh on loopback (validation,
execution, JSON both ways) against a raw zenoh ping-pong with an echo queryable in another
process on the same loopback, in the same run; and the hand proxy's state-stream rate as a
subscriber sees it. Recorder: sustained JSON messages per second into an MCAP file, and fig10 run
with the journal (MCAP, scene) against the same conditioning with nothing recorded.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from benchmarks.common import Figure, ms, timed
from mansoc import experiment
from mansoc.io.bus import BusConfig, Keys, open_session, request_json
from mansoc.io.hardware import spawn_proxies, stop_processes
from mansoc.io.recorder import Recorder

__all__ = ["bus_round_trip", "recorder_cost", "state_stream"]

_ECHO = textwrap.dedent(
    """
    import sys, threading, zenoh
    from mansoc.io.bus import BusConfig, open_session
    s = open_session(BusConfig(connect=(sys.argv[1],)))
    q = s.declare_queryable("bench/echo", lambda query: query.reply("bench/echo", b"{}"))
    threading.Event().wait()
    """
)


def wait_for(session: object, key: str, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            request_json(session, key, {"op": "status"}, timeout=1.0)  # type: ignore[arg-type]
            return
        except Exception:
            time.sleep(0.1)
    raise RuntimeError(f"{key}: no reply within {timeout} s")


def bus_round_trip(n: int = 500) -> list[Figure]:
    config = BusConfig.loopback(prefix="bench")
    endpoint = config.listen[0]
    session = open_session(config)
    keys = Keys("bench")
    with tempfile.TemporaryDirectory() as tmp:
        procs = spawn_proxies(endpoint, "bench", Path(tmp), devices=("hand",))
        echo = subprocess.Popen(
            [sys.executable, "-c", _ECHO, endpoint],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            wait_for(session, keys.hw("hand", "cmd"))
            wait_for(session, "bench/echo")
            cmd = keys.hw("hand", "cmd")
            proxy: list[float] = []
            raw: list[float] = []
            for _ in range(n):  # interleaved, so both see the same machine
                proxy += timed(lambda: request_json(session, cmd, {"op": "status"}), 1)
                raw += timed(lambda: request_json(session, "bench/echo", {"op": "ping"}), 1)
            states: list[float] = []
            sub = session.declare_subscriber(
                keys.hw("hand", "state"), lambda _s: states.append(time.perf_counter())
            )
            time.sleep(2.0)
            sub.undeclare()
        finally:
            stop_processes([*procs, echo])
            session.close()
    ratio = statistics.median(proxy) / statistics.median(raw)
    rate = (len(states) - 1) / (states[-1] - states[0]) if len(states) > 1 else 0.0
    return [
        Figure(
            "bus",
            "hand proxy status command, round trip (loopback, other process)",
            ms(proxy),
            f"raw zenoh ping-pong {ms(raw)}",
            f"{ratio:.2f}x",
            "<= 2x raw",
            ratio <= 2.0,
        ),
        Figure("bus", "hand proxy state stream, as received", f"{rate:.0f} messages/s"),
    ]


def state_stream(rate_hz: float = 2000.0, seconds: float = 2.0) -> list[Figure]:
    """The hand proxy publishing its state at ``rate_hz`` (far above its 50 Hz default): what a
    subscriber in another process receives, and how many sequence numbers it missed."""
    config = BusConfig.loopback(prefix="stream")
    endpoint = config.listen[0]
    session = open_session(config)
    got: list[tuple[float, int]] = []
    proc = subprocess.Popen(
        [sys.executable, "-m", "mansoc.cli", "proxy", "hand", "--connect", endpoint,
         "--prefix", "stream", "--rate", str(rate_hz)],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        wait_for(session, Keys("stream").hw("hand", "cmd"))
        sub = session.declare_subscriber(
            Keys("stream").hw("hand", "state"),
            lambda s: got.append((time.perf_counter(), json.loads(s.payload.to_bytes())["seq"])),
        )
        time.sleep(seconds)
        sub.undeclare()
    finally:
        stop_processes([proc])
        session.close()
    if len(got) < 2:
        return [Figure("bus", f"state stream at {rate_hz:g} Hz", "nothing received")]
    rate = (len(got) - 1) / (got[-1][0] - got[0][0])
    sent = got[-1][1] - got[0][1] + 1
    lost = sent - len(got)
    return [
        Figure(
            "bus",
            f"hand proxy state stream asked for {rate_hz:g} Hz, as received",
            f"{rate:.0f} messages/s",
            f"{sent} published in the window",
            f"{lost} missed ({100 * lost / sent:.1f}%)",
        )
    ]


def recorder_cost(root: Path, messages: int = 20000, repeats: int = 41) -> list[Figure]:
    payload = {"t": 0.0, "value": {"x": [0.1] * 12, "name": "c_index"}}
    schema = {"type": "object"}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        with Recorder(Path(tmp) / "bench.mcap") as rec:
            for i in range(messages):
                rec.write_json("/bench", "bench", schema, {**payload, "t": float(i)})
        rate = messages / (time.perf_counter() - t0)
        exp = experiment.load(root / "configs" / "fig10_four_fingers.yaml", progress=False)
        experiment.condition(exp)  # warm
        off: list[float] = []
        on: list[float] = []
        options = experiment.RunOptions(hardware="none", figure=False)
        for k in range(repeats):  # interleaved, so both see the same machine
            # In turn first and second in its pair: which runs second shows in the ratio.
            for journal in (False, True) if k % 2 == 0 else (True, False):
                if journal:
                    r = experiment.run(exp, Path(tmp) / f"on{k}", options)
                    on.append(float(r.summary["conditioning_s"]))
                else:  # the agent's own time: the span conditioning_s measures
                    off.append(experiment.condition(exp)[0].wall_s)
    # The median of the pairs' ratios: each pair ran back to back, so the machine's drift
    # (±30 % over seconds here) cancels within it.
    slower = statistics.median(a / b for a, b in zip(on, off, strict=True)) - 1
    return [
        Figure("logging", "recorder, sustained JSON messages into MCAP", f"{rate:.0f} messages/s"),
        Figure(
            "logging",
            "fig10 conditioning with the journal (MCAP + scene) on",
            ms(on),
            f"nothing recorded {ms(off)}",
            f"{100 * slower:+.0f}% (median of {repeats} paired ratios)",
            "<= +15%",
            slower <= 0.15,
        ),
    ]
