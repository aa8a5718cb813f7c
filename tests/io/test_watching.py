"""Watching runs on the bus with real processes: runs without hardware, late monitors, replays
to nobody, and the README's monitor lines as written."""

from __future__ import annotations

import json
import re
import shlex
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from mansoc import experiment
from mansoc.io.bridge import RunPublisher
from mansoc.io.bus import BusConfig, Keys, free_port, open_session
from mansoc.io.monitor import MonitorState
from tests.conftest import CONFIGS
from tests.io.processes import mansoc, mansoc_run

pytestmark = pytest.mark.usefixtures("workspace")

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def listener() -> Iterator[tuple[zenoh.Session, str]]:
    ep = f"tcp/127.0.0.1:{free_port()}"
    session = open_session(BusConfig(listen=(ep,)))
    yield session, ep
    session.close()


def _wait_alive(ep: str, timeout: float = 60.0) -> str:
    """The id of the first run alive behind ``ep`` (a session of the test's own asks)."""
    session = open_session(BusConfig(connect=(ep,)))
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for reply in session.liveliness().get("mansoc/run/*/alive", timeout=1.0):
                if reply.ok is not None:
                    return str(reply.ok.key_expr).split("/")[2]
            time.sleep(0.1)
    finally:
        session.close()
    raise AssertionError(f"no run came alive behind {ep}")


def test_the_latest_state_is_answered_to_queries(listener: tuple[zenoh.Session, str]) -> None:
    session, ep = listener
    publisher = RunPublisher(session, Keys(), "r1")
    publisher("/bb/contacts", {"t": 0.0, "value": {"iteration": 1}})
    publisher("/bb/contacts", {"t": 0.1, "value": {"iteration": 2}})
    publisher("/attention", {"t": 0.1, "to": "conditioning"})
    publisher("/hw/arm/state", {"seq": 1})  # on the bus already, under mansoc/hw: not echoed
    client = open_session(BusConfig(connect=(ep,)))
    try:
        deadline = time.monotonic() + 10
        got: dict[str, object] = {}
        while time.monotonic() < deadline and len(got) < 2:
            for reply in client.get("mansoc/run/**", timeout=2.0):
                if reply.ok is not None:
                    got[str(reply.ok.key_expr)] = json.loads(reply.ok.payload.to_bytes())
        assert got == {
            "mansoc/run/r1/bb/contacts": {"t": 0.1, "value": {"iteration": 2}},
            "mansoc/run/r1/attention": {"t": 0.1, "to": "conditioning"},
        }
        narrow = [r.ok for r in client.get("mansoc/run/r1/attention", timeout=2.0) if r.ok]
        assert [str(s.key_expr) for s in narrow] == ["mansoc/run/r1/attention"]
    finally:
        client.close()
        publisher.close()
    assert publisher.published == 3


def test_a_key_nobody_watches_is_not_put_until_someone_does(
    listener: tuple[zenoh.Session, str],
) -> None:
    """Writes to keys no subscriber matches only become their latest (nothing is put); once a
    subscriber matches, every write reaches it, and the latest is still answered."""
    session, ep = listener
    publisher = RunPublisher(session, Keys(), "r2")
    client = open_session(BusConfig(connect=(ep,)))
    got: list[int] = []
    try:
        for i in range(50):
            publisher("/bb/actuation", {"value": {"step": i}})
        assert publisher.published == 50
        sub = client.declare_subscriber(
            "mansoc/run/r2/bb/actuation",
            lambda s: got.append(json.loads(s.payload.to_bytes())["value"]["step"]),
        )
        deadline = time.monotonic() + 10
        while not publisher._matching["mansoc/run/r2/bb/actuation"]:
            assert time.monotonic() < deadline, "the subscriber was never matched"
            time.sleep(0.01)
        for i in range(50, 60):
            publisher("/bb/actuation", {"value": {"step": i}})
        while len(got) < 10 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert got == list(range(50, 60))
        latest = [r.ok for r in client.get("mansoc/run/r2/bb/actuation", timeout=2.0) if r.ok]
        assert [json.loads(s.payload.to_bytes())["value"]["step"] for s in latest] == [59]
        sub.undeclare()
    finally:
        client.close()
        publisher.close()  # what was queued is sent first
    assert publisher.published == 60
    assert publisher.sent == 10  # the ten written while matched, none of the fifty before


def test_a_queried_state_never_overrides_a_live_one() -> None:
    state = MonitorState()
    key = "mansoc/run/r/bb/contacts"
    live = {"writer": "object", "value": {"iteration": 7, "contacts": [{"name": "a"}]}}
    old = {"writer": "object", "value": {"iteration": 5, "contacts": [{"name": "b"}]}}
    state.apply(key, live)
    state.apply(key, old, latest=True)
    assert state.iteration == 7
    assert state.contacts == [{"name": "a"}]
    state.apply("mansoc/run/r/bb/actuation", {"writer": "actuation", "value": {"step": 3}})
    state.apply("mansoc/run/r/bb/fingers", {"writer": "displacement", "value": {"iteration": 3}})
    assert (state.iteration, state.step) == (7, 3)  # actuation steps are not iterations


def test_a_run_without_hardware_is_on_the_bus_when_asked(
    cache_dir: Path, tmp_path: Path, listener: tuple[zenoh.Session, str]
) -> None:
    session, ep = listener
    keys: list[str] = []
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        with lock:
            keys.append(str(sample.key_expr))

    sub = session.declare_subscriber("mansoc/run/**", on_sample)
    p = mansoc_run(
        CONFIGS / "fig4_single_contact.yaml",
        tmp_path / "run",
        "--connect",
        ep,
        "--run-id",
        "nohw",
        cache=cache_dir,
    )
    _, err = p.communicate(timeout=120)
    time.sleep(0.2)
    sub.undeclare()
    assert p.returncode == 0, err
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["hardware"] is None
    with lock:
        seen = set(keys)
    assert {"mansoc/run/nohw/bb/task_error", "mansoc/run/nohw/summary"} <= seen


def _long_hold(tmp_path: Path) -> Path:
    cfg = (CONFIGS / "hold.yaml").read_text().replace("steps: 100\n", "steps: 100000\n")
    assert "steps: 100000" in cfg
    path = tmp_path / "hold_long.yaml"
    path.write_text(cfg)
    return path


def test_a_monitor_that_joins_late_shows_where_the_run_is(cache_dir: Path, tmp_path: Path) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    run = mansoc_run(_long_hold(tmp_path), tmp_path / "run", "--listen", ep, cache=cache_dir)
    run_id = _wait_alive(ep)
    time.sleep(2.0)
    mon = mansoc("monitor", "--connect", ep, "--duration", "1", cache=cache_dir)
    out, err = mon.communicate(timeout=60)
    assert mon.returncode == 0, err
    assert run.poll() is None  # the run is still going: what the monitor shows is current
    run.send_signal(signal.SIGINT)
    _, run_err = run.communicate(timeout=30)
    assert run.returncode == 130, run_err
    assert run_id in out
    # hold conditions, then holds: the conditioning's last iteration (the same in this
    # process: every machine's), the actuation's step and attention.
    conditioned, _ = experiment.condition(experiment.load(CONFIGS / "hold.yaml", progress=False))
    shown = rf"iteration {conditioned.iterations}  actuation step [1-9]\d*"
    assert re.search(shown, out), out
    assert "attention: actuation" in out
    assert re.search(r"│ actuation\s+│ working\s+│ ●", out), out


def test_a_replay_to_nobody_says_so(cache_dir: Path, tmp_path: Path) -> None:
    from mansoc import experiment

    exp = experiment.load(CONFIGS / "fig4_single_contact.yaml", progress=False)
    r = experiment.run(exp, tmp_path / "run", experiment.RunOptions(hardware="none", figure=False))
    p = mansoc("replay", str(r.mcap), "--publish", "--delay", "0.3", "--speed", "50",
               cache=cache_dir)  # fmt: skip
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert "replayed" in out
    assert "nobody was subscribed to mansoc/run/replay-" in err
    assert len(err.strip().splitlines()) == 1


def _readme_block(heading: str) -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split(heading, 1)[1]
    block = section.split("```sh\n", 1)[1].split("```", 1)[0]
    return [line for line in block.splitlines() if line.strip()]


def _command(line: str, ports: dict[str, str]) -> tuple[list[str], bool]:
    """A README line as argv (comment dropped, ports swapped for free ones) and whether it
    runs in the background (``&``)."""
    code = line.split("  #", 1)[0].strip()
    background = code.endswith("&")
    code = code.removesuffix("&").strip()
    for port, free in ports.items():
        code = code.replace(f":{port}", f":{free}")
    argv = shlex.split(code)
    assert argv[0] == ".venv/bin/mansoc", line
    return [sys.executable, "-m", "mansoc.cli", *argv[1:]], background


def test_the_readme_monitor_lines_work_as_written(cache_dir: Path, tmp_path: Path) -> None:
    lines = _readme_block("### Watching a run")
    assert len(lines) == 4
    (tmp_path / "configs").symlink_to(CONFIGS)
    env = {**__import__("os").environ, "MANSOC_CACHE_DIR": str(cache_dir)}
    first = _readme_block("## Usage")[0]
    assert first.startswith(".venv/bin/mansoc run configs/fig7_index_load.yaml --out runs/fig7")
    ports = {p: str(free_port()) for p in ("7447", "7448")}

    def start(line: str) -> tuple[subprocess.Popen[str], bool]:
        argv, background = _command(line, ports)
        proc = subprocess.Popen(
            argv, cwd=tmp_path, env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        return proc, background

    procs: list[subprocess.Popen[str]] = []
    try:
        fig7, _ = start(first)
        procs.append(fig7)
        assert fig7.wait(timeout=120) == 0
        run, bg = start(lines[0])
        procs.append(run)
        assert bg
        _wait_alive(f"tcp/127.0.0.1:{ports['7447']}")
        mon, bg = start(lines[1])
        procs.append(mon)
        assert not bg
        out, err = mon.communicate(timeout=120)
        assert mon.returncode == 0, err
        assert "summary: completed" in out
        assert re.search(r"iteration \d+", out)
        assert run.wait(timeout=60) == 0
        waiting, bg = start(lines[2])
        procs.append(waiting)
        assert bg
        time.sleep(1.5)
        rep, bg = start(lines[3])
        procs.append(rep)
        _, rep_err = rep.communicate(timeout=120)
        assert rep.returncode == 0, rep_err
        assert "nobody" not in rep_err
        out, err = waiting.communicate(timeout=60)
        assert waiting.returncode == 0, err
        fig7_status = json.loads((tmp_path / "runs/fig7/summary.json").read_text())["status"]
        assert f"summary: {fig7_status}" in out
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
            proc.communicate(timeout=10)
