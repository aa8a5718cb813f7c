"""The secure bus with real processes and generated keys, on loopback: mutual TLS lets in only
the CA's identities, access control lets only the runtime command, and a proxy serves one run."""

from __future__ import annotations

import datetime as dt
import json
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
import zenoh

from mansoc.io.bus import JSON, BusConfig, BusError, encode, free_port, open_session, request_json
from mansoc.io.keys import add_identity, init_keys
from mansoc.io.proxies.lease import run_attachment
from mansoc.io.replay import read_run
from mansoc.io.secure import SecureIdentity
from tests.conftest import CONFIGS
from tests.io.processes import mansoc, mansoc_run, proxy_counts, stop


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("keys") / "lab"
    init_keys(root)
    add_identity(root, "monitor", "alice")
    past = dt.datetime.now(dt.UTC) - dt.timedelta(days=10)
    add_identity(root, "monitor", "expired", days=2, not_before=past)
    add_identity(root, "proxy-hand", "old-hand", days=2, not_before=past)
    return root


@pytest.fixture(scope="module")
def other_keys(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("keys") / "elsewhere"
    init_keys(root)
    return root


def _as(keys: Path, role: str, name: str | None = None) -> SecureIdentity:
    return SecureIdentity.load(keys, role, name)


def _client(ep: str, secure: SecureIdentity | None = None) -> zenoh.Config:
    return BusConfig(connect=(ep,), mode="client", secure=secure).zenoh_config()


def _until(cond: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def _session(config: zenoh.Config, timeout: float) -> zenoh.Session:
    """A session on ``config`` once its endpoint listens (a process starting up)."""
    opened: list[zenoh.Session] = []

    def opens() -> bool:
        try:
            opened.append(zenoh.open(config))
        except zenoh.ZError:
            return False
        return True

    assert _until(opens, timeout), "the endpoint never listened"
    return opened[0]


def _alive(session: zenoh.Session, key: str, timeout: float) -> bool:
    """Whether a liveliness token on ``key`` shows up within ``timeout``."""
    seen = threading.Event()
    sub = session.liveliness().declare_subscriber(key, lambda _s: seen.set(), history=True)
    try:
        return seen.wait(timeout)
    finally:
        sub.undeclare()


def test_only_the_cas_unexpired_identities_open_a_session(
    keys: Path, other_keys: Path, cache_dir: Path
) -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    proxy = mansoc("proxy", "hand", "--listen", ep, "--secure", str(keys), cache=cache_dir)
    try:
        _session(_client(ep, _as(keys, "monitor", "alice")), 30).close()
        no_cert = zenoh.Config()
        no_cert.insert_json5("mode", '"client"')
        no_cert.insert_json5("scouting/multicast/enabled", "false")
        no_cert.insert_json5("connect/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
        no_cert.insert_json5(
            "transport/link/tls", json.dumps({"root_ca_certificate": str(keys / "ca.pem")})
        )
        refused = {
            "plain tcp": _client(ep),
            "tls without a certificate": no_cert,
            "another CA's proxy": _client(ep, _as(other_keys, "proxy-hand")),
            "an expired monitor": _client(ep, _as(keys, "monitor", "expired")),
        }
        for what, config in refused.items():
            with pytest.raises(zenoh.ZError, match="Unable to connect"):
                zenoh.open(config)
            assert proxy.poll() is None, what
        assert proxy.poll() is None  # refusing them did the proxy no harm
    finally:
        stop(proxy)


@pytest.mark.parametrize(
    ("keys_of", "name"), [("other", None), ("same", "old-hand")], ids=["other-ca", "expired"]
)
def test_a_proxy_signed_by_another_ca_or_expired_never_joins(
    keys: Path, other_keys: Path, cache_dir: Path, keys_of: str, name: str | None
) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    hub = open_session(BusConfig(listen=(ep,), secure=_as(keys, "runtime")))
    try:
        wrong = other_keys if keys_of == "other" else keys
        extra = ("--identity", name) if name else ()
        bad = mansoc(
            "proxy", "hand", "--connect", ep, "--secure", str(wrong), *extra, cache=cache_dir
        )
        assert not _alive(hub, "mansoc/hw/hand/alive", 6.0)
        stop(bad)
        good = mansoc("proxy", "hand", "--connect", ep, "--secure", str(keys), cache=cache_dir)
        assert _alive(hub, "mansoc/hw/hand/alive", 30.0)  # the same proxy, with its own keys
        stop(good)
    finally:
        hub.close()


def test_only_the_runtime_may_command_a_proxy(keys: Path, cache_dir: Path) -> None:
    """The control of the run test below: a client's command is routed to the proxy — answered
    without access control, dropped with it, unless the client is a runtime."""
    for secure in (False, True):
        ep = f"tcp/127.0.0.1:{free_port()}"
        hub = open_session(BusConfig(listen=(ep,), secure=_as(keys, "runtime") if secure else None))
        sec = ("--secure", str(keys)) if secure else ()
        proxy = mansoc("proxy", "hand", "--connect", ep, *sec, cache=cache_dir)
        try:
            assert _alive(hub, "mansoc/hw/hand/alive", 30.0)
            monitor = zenoh.open(_client(ep, _as(keys, "monitor") if secure else None))
            runtime = zenoh.open(_client(ep, _as(keys, "runtime") if secure else None))
            try:
                if secure:
                    with pytest.raises(BusError, match="no reply"):
                        request_json(monitor, "mansoc/hw/hand/cmd", {"op": "status"}, timeout=2.0)
                else:
                    assert request_json(monitor, "mansoc/hw/hand/cmd", {"op": "status"})["ok"]
                reply = request_json(runtime, "mansoc/hw/hand/cmd", {"op": "status"})
                assert reply["ok"]
                assert reply["state"]["received"] == (1 if secure else 2)
            finally:
                monitor.close()
                runtime.close()
        finally:
            stop(proxy)
            hub.close()


def _hold(tmp_path: Path, hardware: str, seconds: float) -> Path:
    cfg = yaml.safe_load((CONFIGS / "hold.yaml").read_text())
    cfg["hardware"] = hardware
    cfg["actuation"]["duration_s"] = seconds
    path = tmp_path / f"hold-{hardware}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


@pytest.mark.slow
def test_a_monitor_watches_the_run_and_its_thousand_commands_are_denied(
    keys: Path, cache_dir: Path, tmp_path: Path
) -> None:
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "run"
    run = mansoc_run(
        _hold(tmp_path, "embedded", 4.0),
        out,
        "--listen",
        ep,
        "--secure",
        str(keys),
        "--run-id",
        "secure-hold",
        cache=cache_dir,
    )
    monitor = _session(_client(ep, _as(keys, "monitor", "alice")), 60)
    keys_seen: set[str] = set()
    sub = monitor.declare_subscriber(
        "mansoc/run/**", lambda s: keys_seen.add(str(s.key_expr).removeprefix("mansoc/run/"))
    )
    try:
        assert _until(lambda: "secure-hold/bb/hw_hand" in keys_seen, 60), keys_seen
        answered: list[zenoh.Reply] = []
        done = threading.Semaphore(0)
        # Valid commands, naming the run itself: only access control can keep them out.
        for _ in range(1000):
            monitor.get(
                "mansoc/hw/hand/cmd",
                zenoh.handlers.Callback(answered.append, done.release),
                payload=encode({"op": "open"}),
                encoding=JSON,
                attachment=run_attachment("secure-hold"),
                timeout=5.0,
            )
        for _ in range(1000):
            assert done.acquire(timeout=10)
        assert answered == []  # all 1,000 denied
        _, stderr = run.communicate(timeout=120)
        assert run.returncode == 0, stderr
    finally:
        sub.undeclare()
        monitor.close()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["hardware"]["lost"] == {}  # the proxy stayed alive throughout
    assert "secure-hold/summary" in keys_seen  # the monitor had the run's stream to the end
    assert "secure-hold/bb/actuation" in keys_seen
    # The hand executed the run's own commands (as the run recorded them) and nothing of the
    # monitor's: no command was rejected or denied, none even reached it.
    replies = [m.data for m in read_run(out / "run.mcap").topic("/hw/hand/reply")]
    own = [r for r in replies if r["ok"] and r["op"] not in ("status", "lease")]
    assert {r["op"] for r in own} >= {"open", "object", "preshape", "grasp"}
    assert proxy_counts(out / "proxy-hand.log") == (len(own), 0, 0)


def test_listening_beyond_loopback_needs_secure(tmp_path: Path, cache_dir: Path) -> None:
    config = str(CONFIGS / "fig4_single_contact.yaml")
    port = free_port("0.0.0.0")
    p = mansoc(
        "run",
        config,
        "--out",
        str(tmp_path / "a"),
        "-q",
        "--listen",
        f"tcp/0.0.0.0:{port}",
        cache=cache_dir,
    )
    _, stderr = p.communicate(timeout=120)
    assert p.returncode == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert "--secure" in lines[0]
    assert "tcp/0.0.0.0" in lines[0]
    assert not (tmp_path / "a").exists()  # nothing written
    p = mansoc(
        "run",
        config,
        "--out",
        str(tmp_path / "b"),
        "-q",
        "--no-figure",
        "--listen",
        f"tcp/0.0.0.0:{port}",
        "--insecure",
        cache=cache_dir,
    )
    _, stderr = p.communicate(timeout=120)
    assert p.returncode == 0, stderr
    assert [line for line in stderr.splitlines() if "warning" in line] == [
        f"mansoc: warning: listening on tcp/0.0.0.0:{port} without --secure: anyone who"
        " reaches it may command the hardware"
    ]


@pytest.mark.slow
def test_a_second_runtime_is_refused_naming_the_owner_and_the_first_completes(
    cache_dir: Path, tmp_path: Path
) -> None:
    ep_arm, ep_hand = (f"tcp/127.0.0.1:{free_port()}" for _ in range(2))
    arm = mansoc("proxy", "arm", "--listen", ep_arm, cache=cache_dir)
    hand = mansoc("proxy", "hand", "--listen", ep_hand, cache=cache_dir)
    owners: list[str | None] = []
    watcher = _session(_client(ep_hand), 30)
    try:
        sub = watcher.declare_subscriber(
            "mansoc/hw/hand/state",
            lambda s: owners.append(json.loads(s.payload.to_bytes())["owner"]),
        )
        config = _hold(tmp_path, "external", 8.0)
        hw = ("--connect", ep_arm, "--connect", ep_hand)
        first = mansoc_run(config, tmp_path / "first", *hw, "--run-id", "first", cache=cache_dir)
        assert _until(lambda: bool(owners) and owners[-1] == "first", 60), owners[-3:]
        second = mansoc_run(config, tmp_path / "second", *hw, "--run-id", "second", cache=cache_dir)
        _, stderr2 = second.communicate(timeout=120)
        assert first.poll() is None, "the first run ended before the second was refused"
        _, stderr1 = first.communicate(timeout=120)
        sub.undeclare()
    finally:
        watcher.close()
    assert second.returncode == 3, stderr2
    refused = json.loads((tmp_path / "second" / "summary.json").read_text())
    assert refused["status"] == "aborted"
    assert "owned by run 'first'" in refused["reason"]
    assert "owned by run 'first'" in stderr2
    assert first.returncode == 0, stderr1
    done = json.loads((tmp_path / "first" / "summary.json").read_text())
    assert done["status"] == "completed"
    assert done["hardware"]["lost"] == {}
    assert owners[-1] is None  # the first run gave the lease back at its end
    stop(arm, hand)


def test_the_lease_goes_with_its_runs_liveliness(cache_dir: Path, tmp_path: Path) -> None:
    """A run's heartbeat keeps its lease; a run that vanishes (its session closed, its token
    gone) leaves the proxy free for the next at once; while it lived, another run was denied
    and nothing of it executed."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    hand = mansoc("proxy", "hand", "--listen", ep, cache=cache_dir)
    peer = BusConfig(connect=(ep,)).zenoh_config()
    sessions = [_session(peer, 30)]
    try:
        ghost = sessions[0]
        assert _alive(ghost, "mansoc/hw/hand/alive", 30.0)
        token = ghost.liveliness().declare_token("mansoc/run/ghost/alive")
        cmd = "mansoc/hw/hand/cmd"
        taken = request_json(ghost, cmd, {"op": "lease"}, attachment=run_attachment("ghost"))
        assert taken["owner"] == "ghost"
        other = _session(peer, 10)
        sessions.append(other)
        denied = request_json(other, cmd, {"op": "open"}, attachment=run_attachment("next"))
        assert not denied["ok"]
        assert "owned by run 'ghost'" in denied["error"]
        for _ in range(12):  # 3 s of heartbeats keep it, past the lease's 2 s
            ghost.put("mansoc/run/ghost/heartbeat", b'{"run": "ghost"}')
            time.sleep(0.25)
        assert request_json(other, cmd, {"op": "status"})["state"]["owner"] == "ghost"
        token.undeclare()
        ghost.close()  # gone: no release was sent
        sessions.remove(ghost)

        def free() -> bool:
            state = request_json(other, cmd, {"op": "status"})["state"]
            return bool(state["owner"] is None)

        assert _until(free, 1.5)  # at once, not after the 2 s the heartbeat's silence takes
        reply = request_json(other, cmd, {"op": "open"}, attachment=run_attachment("next"))
        assert reply["ok"], reply
        state = request_json(other, cmd, {"op": "status"})["state"]
        assert state["owner"] == "next"
        assert state["denied"] == 1
        assert state["executed"] == 1  # the next run's open; nothing of the denied one
    finally:
        for s in sessions:
            s.close()
        stop(hand)
