"""Integration with real processes: zenoh sessions on loopback, proxy processes, MCAP files."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
import zenoh
from mcap.reader import make_reader

from mansoc.io.bus import BusConfig, free_port, open_session, request_json
from mansoc.io.replay import read_run, story
from tests.conftest import CONFIGS, slow_fig10
from tests.io.processes import mansoc, proxies_of, stop

pytestmark = pytest.mark.usefixtures("workspace")  # the workspace cache is warm


@pytest.fixture
def listener() -> Iterator[tuple[zenoh.Session, str]]:
    """A plain zenoh session of the test's own, listening on an ephemeral loopback port."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    session = open_session(BusConfig(listen=(ep,)))
    yield session, ep
    session.close()


def test_embedded_run_executes_the_grasp_and_is_watched_live(
    cache_dir: Path, tmp_path: Path, listener: tuple[zenoh.Session, str]
) -> None:
    session, test_ep = listener
    seen: dict[str, int] = {}
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        parts = str(sample.key_expr).split("/")
        json.loads(sample.payload.to_bytes())  # every payload is JSON
        with lock:
            key = "/".join(parts[3:])
            seen[key] = seen.get(key, 0) + 1

    sub = session.declare_subscriber("mansoc/run/**", on_sample)
    port = free_port()
    out = tmp_path / "run"
    p = mansoc(
        "run",
        str(CONFIGS / "fig10_four_fingers.yaml"),
        "--out",
        str(out),
        "-q",
        "--listen",
        f"tcp/127.0.0.1:{port}",
        "--connect",
        test_ep,
        "--run-id",
        "it1",
        cache=cache_dir,
    )
    _, stderr = p.communicate(timeout=180)
    sub.undeclare()
    assert p.returncode == 0, stderr
    # The second process saw the run live: agent status, blackboard keys, attention, summary.
    for key in (
        "agent/object",
        "agent/hand",
        "agent/finger",
        "agent/conditioning",
        "bb/task_error",
        "bb/contacts",
        "bb/fingers",
        "bb/hand_frame",
        "bb/hw_hand",
        "bb/hw_arm",
        "attention",
        "summary",
    ):
        assert seen.get(key, 0) > 0, key
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "converged"  # fig10 ends at a local minimum of the distance error
    hw = s["hardware"]
    assert hw["mode"] == "embedded"
    assert hw["lost"] == {}
    assert hw["execution"]["ok"]
    assert hw["execution"]["contacts_made"] == 4
    assert all(f["contact"] == "tip" and 0 < f["tension"] < 1.0 for f in hw["execution"]["fingers"])
    assert hw["proxies"]["arm"]["executed"] == 1
    assert hw["proxies"]["hand"]["executed"] == 4  # open, object, preshape, grasp
    assert [sw["to"] for sw in s["attention_switches"]] == ["conditioning", None, "execution", None]
    # Everything on the bus is in the MCAP too.
    log = read_run(out / "run.mcap")
    # The run stopping its proxies is no fault.
    assert [m.data["message"] for m in log.topic("/log") if m.data["level"] == "error"] == []
    topics = {m.topic for m in log.messages}
    assert {
        "/hw/arm/cmd",
        "/hw/arm/reply",
        "/hw/arm/state",
        "/hw/hand/cmd",
        "/hw/hand/reply",
        "/hw/hand/state",
    } <= topics
    arm_ops = [m.data["op"] for m in log.topic("/hw/arm/cmd")]
    assert arm_ops[0] == "lease"  # the run takes the arm's lease before it commands it
    arm_cmd = next(m.data for m in log.topic("/hw/arm/cmd") if m.data["op"] == "move")
    assert arm_cmd["val"].splitlines()[1].startswith("SET grasp = TRANS(")
    assert proxies_of(port) == []  # the embedded proxies were stopped


def _kill_mid_run(
    cache: Path, tmp_path: Path, how: signal.Signals, hand_args: tuple[str, ...] = ()
) -> tuple[subprocess.Popen[str], float, Path, list[subprocess.Popen[str]]]:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    arm = mansoc("proxy", "arm", "--connect", ep, cache=cache)
    hand = mansoc("proxy", "hand", "--connect", ep, *hand_args, cache=cache)
    out = tmp_path / "run"
    run = mansoc(
        "run",
        str(slow_fig10(tmp_path, "external")),
        "--out",
        str(out),
        "-q",
        "--listen",
        ep,
        "--no-figure",
        cache=cache,
    )
    # Watch the run on the bus from the test's own session: kill once the society is working.
    watcher = open_session(BusConfig(connect=(ep,)))
    working = threading.Event()
    sub = watcher.declare_subscriber("mansoc/run/*/bb/hand_score", lambda _s: working.set())
    try:
        assert working.wait(60), "the society never started"
        time.sleep(0.5)
    finally:
        sub.undeclare()
        watcher.close()
    assert run.poll() is None, "the run ended before the fault"
    t_kill = time.time_ns()
    os.kill(hand.pid, how)
    return run, t_kill, out, [arm, hand]


@pytest.mark.parametrize(
    ("how", "cause", "hand_args"),
    [
        (signal.SIGKILL, "liveliness token lost", ()),
        (signal.SIGSTOP, "heartbeat stale", ()),
        (signal.SIGKILL, "liveliness token lost", ("--sim", "mujoco")),
    ],
)
def test_a_proxy_dying_mid_run_aborts_within_a_second(
    cache_dir: Path, tmp_path: Path, how: signal.Signals, cause: str, hand_args: tuple[str, ...]
) -> None:
    run, t_kill, out, proxies = _kill_mid_run(cache_dir, tmp_path, how, hand_args)
    try:
        _, stderr = run.communicate(timeout=30)
    finally:
        if how == signal.SIGSTOP:
            os.kill(proxies[1].pid, signal.SIGKILL)
        stop(*proxies)
    assert run.returncode == 3, stderr
    assert "aborted" in stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "aborted"
    assert s["reason"].startswith("hand proxy lost")
    assert cause in s["reason"]
    log = read_run(out / "run.mcap")
    assert log.complete
    halt = [m for m in log.topic("/attention") if m.data["to"] == "halt"]
    assert len(halt) == 1
    assert halt[0].data["cause"] == s["reason"]
    assert (halt[0].log_time_ns - t_kill) / 1e9 < 1.0
    later = [
        m for m in log.messages if m.topic.endswith("/cmd") and m.log_time_ns > halt[0].log_time_ns
    ]
    assert later == []  # no command sent after the halt
    st = story(log)
    assert (st["status"], st["reason"]) == ("aborted", s["reason"])


def _malformed(rng: random.Random, device: str) -> bytes:
    """One malformed or out-of-range command (as raw bytes)."""
    n = rng.uniform(-1e6, 1e6)
    common: list[Any] = [
        b"",
        b"\x00\xff\xfe",
        b"not json",
        b"[1, 2, 3]",
        b"42",
        b'"move"',
        b"{}",
        b'{"op": 7}',
        b'{"op": "dance"}',
        b"{" * 50,
        b'{"op": "status", "extra": 1}',
        json.dumps({"op": "move" if device == "arm" else "grasp", "x": "y" * 70_000}).encode(),
    ]
    if device == "arm":
        specific = [
            {"op": "move"},
            {"op": "move", "val": 12},
            {"op": "move", "val": "MOVE nowhere"},
            {"op": "move", "val": f"SET a = TRANS({n}, {n}, {n}, 0, 0, 0)\nMOVE a"},
            {"op": "move", "val": "SET a = TRANS(5000, 0, 0, 0, 0, 0)\nMOVE a"},
            {"op": "move", "val": "SET a = TRANS(1, 2, 3, 4, 5)\nMOVE a"},
            {"op": "move", "val": "SPEED 0\nSET a = TRANS(400, 0, 800, 0, 0, 0)\nMOVE a"},
            {"op": "move", "val": "SET a = TRANS(400, 0, 800, 0, 0, 0)"},
            {"op": "move", "val": "DRIVE 1, 10, 50"},
        ]
    else:
        site = [rng.uniform(-0.1, 0.3) for _ in range(3)]
        specific = [
            {"op": "grasp"},
            {"op": "grasp", "fingers": []},
            {"op": "grasp", "fingers": "index"},
            {"op": "grasp", "fingers": [{"name": "pinky", "site": site}]},
            {"op": "grasp", "fingers": [{"name": "index", "site": site[:2]}]},
            {"op": "grasp", "fingers": [{"name": "index", "site": [float("nan"), 0, 0]}]},
            {"op": "grasp", "fingers": [{"name": "index", "site": [n, n, n]}]},
            {
                "op": "grasp",
                "fingers": [{"name": "index", "site": site, "stiffness": [[1, 2, 3]] * 3}],
            },
            {
                "op": "grasp",
                "fingers": [
                    {"name": "index", "site": site, "stiffness": [[-5, 0, 0], [0, 1, 0], [0, 0, 1]]}
                ],
            },
            {
                "op": "grasp",
                "fingers": [
                    {
                        "name": "index",
                        "site": site,
                        "stiffness": [[1e6, 0, 0], [0, 1, 0], [0, 0, 1]],
                    }
                ],
            },
            {"op": "grasp", "fingers": [{"name": "index", "site": site}] * 2},
            {"op": "grasp", "fingers": [{"name": "index", "site": site}], "timeout_s": 1e9},
            {"op": "grasp", "fingers": [{"name": "index", "site": [0.9, 0.9, 0.9]}]},
            {"op": "grasp", "fingers": [{"name": "index", "site": site, "distal": [0, 0, 0]}]},
            {"op": "grasp", "fingers": [{"name": "index", "site": site}], "guarded": "yes"},
            {"op": "object", "shape": "torus", "radius": 0.05},
            {"op": "object", "shape": "cylinder", "radius": -1, "hand_frame": {}},
            {
                "op": "object",
                "shape": "sphere",
                "radius": 0.05,
                "hand_frame": {"position": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 2]},
            },
            {"op": "open", "timeout_s": -1},
        ]
    pick = rng.choice(common + specific)
    if isinstance(pick, bytes):
        return pick
    return json.dumps(pick).encode()  # Python's json writes NaN; proxies must refuse it


@pytest.mark.parametrize(
    ("device", "extra"), [("arm", ()), ("hand", ()), ("hand", ("--sim", "mujoco"))]
)
def test_a_thousand_bad_commands_are_all_refused(
    cache_dir: Path, listener: tuple[zenoh.Session, str], device: str, extra: tuple[str, ...]
) -> None:
    session, ep = listener
    proxy = mansoc("proxy", device, "--connect", ep, *extra, cache=cache_dir)
    try:
        key = f"mansoc/hw/{device}/cmd"
        deadline = time.monotonic() + 20
        while True:
            try:
                request_json(session, key, {"op": "status"}, timeout=1.0)
                break
            except Exception:
                assert time.monotonic() < deadline, "proxy did not come up"
        rng = random.Random(1234)
        errors = 0
        for _ in range(1000):
            replies = list(session.get(key, payload=_malformed(rng, device), timeout=10.0))
            assert len(replies) == 1
            data = json.loads(replies[0].ok.payload.to_bytes())
            assert data["ok"] is False
            assert isinstance(data["error"], str)
            assert data["error"]
            errors += 1
        assert errors == 1000
        state = request_json(session, key, {"op": "status"})["state"]
        assert state["rejected"] == 1000
        assert state["executed"] == 0
        assert state["failed"] == 0
        assert proxy.poll() is None  # still alive
    finally:
        proxy.terminate()
        proxy.communicate(timeout=10)
    assert proxy.returncode == 0


def test_monitor_shows_a_replay(cache_dir: Path, tmp_path: Path) -> None:
    from mansoc import experiment

    exp = experiment.load(CONFIGS / "fig8_index_thumb.yaml", progress=False)
    r = experiment.run(exp, tmp_path / "run", experiment.RunOptions(hardware="none", figure=False))
    port = free_port()
    mon = mansoc(
        "monitor",
        "--listen",
        f"tcp/127.0.0.1:{port}",
        "--until-summary",
        "--duration",
        "60",
        "--run",
        "replay-x",
        cache=cache_dir,
    )
    time.sleep(1.0)
    rep = mansoc(
        "replay",
        str(r.mcap),
        "--publish",
        "--connect",
        f"tcp/127.0.0.1:{port}",
        "--speed",
        "20",
        "--run-id",
        "replay-x",
        cache=cache_dir,
    )
    rep_out, rep_err = rep.communicate(timeout=60)
    assert rep.returncode == 0, rep_err
    assert "as run replay-x" in rep_out
    mon_out, mon_err = mon.communicate(timeout=60)
    assert mon.returncode == 0, mon_err
    assert "replay-x" in mon_out
    assert f"summary: {r.summary['status']}" in mon_out
    for name in ("conditioning", "object", "hand", "finger", "c_index", "c_thumb"):
        assert name in mon_out


def test_a_truncated_mcap_is_recovered(cache_dir: Path, tmp_path: Path) -> None:
    from mansoc import experiment

    exp = experiment.load(CONFIGS / "fig5_two_sites.yaml", progress=False)
    r = experiment.run(exp, tmp_path / "run", experiment.RunOptions(figure=False))
    data = r.mcap.read_bytes()
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(data[: int(len(data) * 0.6)])
    readable = read_run(broken)
    assert not readable.complete
    fixed = tmp_path / "fixed.mcap"
    p = mansoc("replay", "--recover", str(broken), "-o", str(fixed), cache=cache_dir)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert f"{len(readable.messages)} messages recovered" in out
    with fixed.open("rb") as fh:
        reader = make_reader(fh)
        assert reader.get_summary() is not None
        assert sum(1 for _ in reader.iter_messages()) == len(readable.messages)
    again = read_run(fixed)
    assert again.complete
    assert again.metadata == readable.metadata
    assert [m.data for m in again.messages if m.encoding == "json"] == [
        m.data for m in readable.messages if m.encoding == "json"
    ]


def run_embedded(cache: Path, tmp_path: Path, config: str, **changes: Any) -> Path:
    """Run a shipped config with embedded proxies and top-level ``changes``; its output dir."""
    cfg = yaml.safe_load((CONFIGS / config).read_text())
    cfg["hardware"] = "embedded"
    for key, value in changes.items():
        cfg[key] = {**cfg.get(key, {}), **value} if isinstance(value, dict) else value
    path = tmp_path / f"variant-{config}"
    path.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "run"
    p = mansoc("run", str(path), "--out", str(out), "-q", "--no-figure", cache=cache)
    _, stderr = p.communicate(timeout=180)
    assert p.returncode == 0, stderr
    return out


def test_intermediate_states_go_to_the_arm_while_planning(cache_dir: Path, tmp_path: Path) -> None:
    # Small hand steps: fig6 plans in milliseconds otherwise, before a second move could go out.
    out = run_embedded(
        cache_dir,
        tmp_path,
        "fig6_index_isotropic.yaml",
        execution={"states": "intermediate"},
        conditioning={
            "hand_step": 0.00005,
            "hand_rotation_step_deg": 0.02,
            "max_iterations": 20000,
        },
    )
    log = read_run(out / "run.mcap")
    moves = [m for m in log.topic("/hw/arm/cmd") if m.data["op"] == "move"]
    conditioning_end = next(
        m.log_time_ns for m in log.topic("/attention") if m.data["to"] == "execution"
    )
    assert sum(1 for m in moves if m.log_time_ns < conditioning_end) >= 2  # sent while planning
    replies = [m.data for m in log.topic("/hw/arm/reply") if m.data.get("op") == "move"]
    assert replies
    assert all(r["ok"] for r in replies)
    s = json.loads((out / "summary.json").read_text())
    assert s["hardware"]["execution"]["ok"]


def test_embedded_proxies_do_not_outlive_a_killed_runtime(cache_dir: Path, tmp_path: Path) -> None:
    port = free_port()
    run = mansoc(
        "run",
        str(slow_fig10(tmp_path, "embedded")),
        "--out",
        str(tmp_path / "run"),
        "-q",
        "--no-figure",
        "--listen",
        f"tcp/127.0.0.1:{port}",
        "--proxy-nice",
        "10",
        cache=cache_dir,
    )
    deadline = time.monotonic() + 30
    while len(proxies_of(port)) < 2:
        assert time.monotonic() < deadline, "the proxies never started"
        time.sleep(0.1)
    time.sleep(1.0)
    # --proxy-nice: below the run's priority, every thread of them (docs/performance.md).
    for pid in proxies_of(port):
        threads = os.listdir(f"/proc/{pid}/task")
        assert len(threads) > 1
        for tid in threads:
            assert os.getpriority(os.PRIO_PROCESS, int(tid)) == 10
    assert os.getpriority(os.PRIO_PROCESS, run.pid) == os.getpriority(os.PRIO_PROCESS, 0)
    run.kill()
    run.communicate(timeout=10)
    deadline = time.monotonic() + 5
    while proxies_of(port):
        assert time.monotonic() < deadline, f"proxies left running: {proxies_of(port)}"
        time.sleep(0.1)


def test_a_proxy_whose_runtime_died_while_it_started_stops_at_once(cache_dir: Path) -> None:
    """The runtime named by --parent-pid is already gone (the proxy was re-parented while it was
    still importing): the proxy stops instead of serving for ever."""
    gone = subprocess.Popen(["true"])
    gone.wait()
    port = free_port()
    proxy = mansoc(
        "proxy", "arm", "--connect", f"tcp/127.0.0.1:{port}", "--parent-pid", str(gone.pid),
        cache=cache_dir,
    )  # fmt: skip
    _, stderr = proxy.communicate(timeout=30)
    assert proxy.returncode == 0, stderr
    mine = mansoc(
        "proxy", "arm", "--connect", f"tcp/127.0.0.1:{port}", "--parent-pid", str(os.getpid()),
        cache=cache_dir,
    )  # fmt: skip
    time.sleep(3.0)
    assert mine.poll() is None  # its parent is alive: it serves
    stop(mine)


def test_a_niceness_out_of_range_is_refused(cache_dir: Path, tmp_path: Path) -> None:
    proxy = mansoc(
        "proxy", "arm", "--connect", f"tcp/127.0.0.1:{free_port()}", "--nice", "25",
        cache=cache_dir,
    )  # fmt: skip
    _, stderr = proxy.communicate(timeout=30)
    assert proxy.returncode == 2
    assert stderr.strip().splitlines() == [stderr.strip()]
    assert "--nice must be from 0 to 19" in stderr
    run = mansoc(
        "run", str(CONFIGS / "hold.yaml"), "--out", str(tmp_path / "run"), "--hardware",
        "embedded", "--proxy-nice", "-1", cache=cache_dir,
    )  # fmt: skip
    _, stderr = run.communicate(timeout=60)
    assert run.returncode == 2
    assert stderr.strip().splitlines() == [stderr.strip()]
    assert "--proxy-nice must be from 0 to 19" in stderr
    assert not (tmp_path / "run").exists()


def test_actuation_commands_follow_on_the_hand_proxy(cache_dir: Path, tmp_path: Path) -> None:
    out = run_embedded(cache_dir, tmp_path, "hold.yaml", actuation={"steps": 20})
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "completed"
    log = read_run(out / "run.mcap")
    start = next(m.log_time_ns for m in log.topic("/attention") if m.data["to"] == "actuation")
    tracking = [
        m
        for m in log.topic("/hw/hand/cmd")
        if m.log_time_ns > start and m.data["op"] == "grasp" and not m.data["guarded"]
    ]
    # The grip before the first step (the grasp as sensed), then every fifth of the 20 steps,
    # streamed: a set-point due while the one before is on its way replaces any not yet sent,
    # so between 2 and 5 go out — the last always, once the last step is taken.
    assert 2 <= len(tracking) <= 5
    assert all("force" in f for f in tracking[0].data["fingers"])
    steps = log.topic("/bb/actuation")
    assert tracking[0].log_time_ns < steps[0].log_time_ns < tracking[1].log_time_ns
    assert tracking[-1].log_time_ns > steps[-1].log_time_ns
    replies = [m.data for m in log.topic("/hw/hand/reply") if m.log_time_ns > start]
    assert len(replies) == len(tracking)
    assert all(r["ok"] for r in replies)
    assert all(f["status"] in ("converged", "contact") for r in replies for f in r["fingers"])
