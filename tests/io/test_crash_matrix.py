"""The crash matrix: SIGKILL the runtime, the arm proxy or the hand proxy, during conditioning,
execution or actuation, with real processes on loopback zenoh.

Whatever dies, the MCAP file is readable (recovered when the runtime itself was killed), no
proxy is left running, and the summary, when there is one, tells what happened: a dead proxy
ends the run ``aborted`` naming it (exit code 3); a killed runtime leaves no summary claiming
anything.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml
import zenoh

from mansoc.io.bus import BusConfig, free_port, open_session
from mansoc.io.replay import RecordedMessage, read_run, recover, story
from tests.conftest import CONFIGS, SLOW_CONDITIONING
from tests.io.processes import mansoc, proxies_of

pytestmark = pytest.mark.usefixtures("workspace")

# What to wait for on the bus before the kill: the society at work in each stage of the run.
STAGES = {
    "conditioning": "mansoc/run/*/bb/hand_score",
    "execution": "mansoc/run/*/attention",
    "actuation": "mansoc/run/*/bb/equilibrium",
}


def _config(tmp_path: Path, stage: str) -> Path:
    cfg = yaml.safe_load((CONFIGS / "hold.yaml").read_text())
    cfg["hardware"] = "embedded"
    cfg["actuation"]["steps"] = 5000  # long enough to be killed in
    if stage == "conditioning":  # small steps: conditioning lasts long enough to be killed in
        cfg["conditioning"].update(SLOW_CONDITIONING)
    path = tmp_path / "crash.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def _holder(messages: list[RecordedMessage]) -> str | None:
    """Who held the attention last among ``messages``."""
    switches = [m.data["to"] for m in messages if m.topic == "/attention"]
    return switches[-1] if switches else None


@contextmanager
def _watching(stage: str) -> Iterator[tuple[str, threading.Event, list[str | None]]]:
    """A session of the test's own, listening before the run starts (the run connects to it),
    so no sign of the stage can go out before the subscription is in place; and the attention
    holders as the bus told them live (a killed runtime's file may lack its last moments).

    The stage is reached once both have come: its sign and the attention's switch to it. They
    travel on different keys, which zenoh delivers in no order to each other (the sign of
    actuation can come before the switch it follows)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    watcher = open_session(BusConfig(listen=(ep,)))
    reached = threading.Event()
    holders: list[str | None] = []
    signed = threading.Event()
    lock = threading.Lock()

    def check() -> None:
        if signed.is_set() and holders and holders[-1] == stage:
            reached.set()

    def seen(sample: zenoh.Sample) -> None:
        if stage != "execution" or b'"to":"execution"' in sample.payload.to_bytes():
            with lock:
                signed.set()
                check()

    def switched(sample: zenoh.Sample) -> None:
        with lock:
            holders.append(json.loads(sample.payload.to_bytes())["to"])
            check()

    subs = [
        watcher.declare_subscriber(STAGES[stage], seen),
        watcher.declare_subscriber("mansoc/run/*/attention", switched),
    ]
    try:
        yield ep, reached, holders
    finally:
        for sub in subs:
            sub.undeclare()
        watcher.close()


@pytest.mark.parametrize("stage", ["conditioning", "execution", "actuation"])
@pytest.mark.parametrize("victim", ["runtime", "arm", "hand"])
def test_sigkill(cache_dir: Path, tmp_path: Path, victim: str, stage: str) -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "run"
    with _watching(stage) as (watch_ep, reached, holders):
        run = mansoc(
            "run", str(_config(tmp_path, stage)), "--out", str(out), "-q", "--no-figure",
            "--listen", ep, "--connect", watch_ep, cache=cache_dir,
        )  # fmt: skip
        assert reached.wait(90), f"the run never reached {stage}"
        if stage == "execution":
            time.sleep(0.2)  # the hand is moving
        assert run.poll() is None, "the run ended before the fault"
        at_kill = holders[-1] if holders else None
        if victim == "runtime":
            run.kill()
        else:
            pids = proxies_of(port, victim)
            assert len(pids) == 1
            os.kill(pids[0], signal.SIGKILL)
    # The kill landed in the stage named, as the run said on the bus at that moment.
    assert at_kill == stage, holders
    _, stderr = run.communicate(timeout=60)
    deadline = time.monotonic() + 10
    while proxies_of(port):  # no proxy outlives the run, whoever died
        assert time.monotonic() < deadline, f"proxies left running: {proxies_of(port)}"
        time.sleep(0.1)
    summary = out / "summary.json"
    if victim == "runtime":
        assert run.returncode == -signal.SIGKILL
        assert not summary.exists()  # nothing claims an outcome the run never reached
        broken = read_run(out / "run.mcap")
        assert not broken.complete
        assert broken.messages  # readable up to the kill
        fixed = tmp_path / "fixed.mcap"
        count, _ = recover(out / "run.mcap", fixed)
        assert count == len(broken.messages)
        assert read_run(fixed).complete
        # What the file holds of the attention agrees with the bus, up to its last flush.
        recorded = [m.data["to"] for m in broken.topic("/attention")]
        assert recorded == holders[: len(recorded)]
        return
    assert run.returncode == 3, stderr
    s = json.loads(summary.read_text())
    assert s["status"] == "aborted"
    assert s["reason"].startswith(f"{victim} proxy lost")
    log = read_run(out / "run.mcap")
    assert log.complete
    st = story(log)
    assert (st["status"], st["reason"]) == (s["status"], s["reason"])
    halts = [m for m in log.topic("/attention") if m.data["to"] == "halt"]
    assert len(halts) == 1
    # The fault landed in the stage named, by the file's account too.
    assert _holder([m for m in log.messages if m.log_time_ns < halts[0].log_time_ns]) == stage
    assert not [
        m for m in log.messages if m.topic.endswith("/cmd") and m.log_time_ns > halts[0].log_time_ns
    ]
