"""A busy bus: 20 monitors and a client flooding the command keys with garbage at 10,000
messages/s, for the whole of a hold on the embedded proxies (the timing: ``make bench``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from mansoc.config import hand_model_path, load_hand_model
from mansoc.experiment.running import FORWARD_COMMANDS_HZ
from mansoc.io.bus import BusConfig, free_port
from mansoc.io.load import GARBAGE, BusLoad
from mansoc.io.proxies.arm import ArmProxy
from mansoc.io.proxies.commands import CommandError
from mansoc.io.proxies.hand import HandProxy
from mansoc.io.replay import read_run
from tests.conftest import CONFIGS
from tests.io.processes import mansoc_run, proxy_counts


@pytest.mark.parametrize("raw", GARBAGE)
def test_every_garbage_command_is_refused_by_both_proxies(raw: bytes) -> None:
    config = BusConfig()
    proxies = (ArmProxy(config), HandProxy(config, load_hand_model(hand_model_path("utah_mit"))))
    for proxy in proxies:
        with pytest.raises(CommandError):
            proxy.validate(proxy.parse(raw))


@pytest.mark.slow
def test_a_hold_completes_under_monitors_and_a_garbage_flood(
    cache_dir: Path, tmp_path: Path
) -> None:
    cfg = yaml.safe_load((CONFIGS / "hold.yaml").read_text())
    cfg["hardware"] = "embedded"
    cfg["actuation"]["duration_s"] = 3.0
    config = tmp_path / "hold.yaml"
    config.write_text(yaml.safe_dump(cfg))
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "run"
    run = mansoc_run(config, out, "--listen", ep, cache=cache_dir)
    load = BusLoad(ep, monitors=20, rate_hz=10_000)
    load.start(timeout=60)
    try:
        _, stderr = run.communicate(timeout=300)
    finally:
        counts = load.stop()
    assert run.returncode == 0, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["hardware"]["lost"] == {}
    # The flood reached the proxies (insecure: anyone may send; the run's session forwards a
    # few a second of it) and every garbage command that got an answer was refused.
    assert counts.sent > 1000
    assert counts.refused > 0
    assert counts.accepted == 0
    assert counts.monitors_fed == 20  # every monitor had the run's stream
    assert counts.samples > 1000
    # Each proxy executed the run's own commands, as the run recorded them, and nothing else.
    log = read_run(out / "run.mcap")
    for device in ("arm", "hand"):
        replies = [m.data for m in log.topic(f"/hw/{device}/reply")]
        own = [r for r in replies if r["ok"] and r["op"] not in ("status", "lease")]
        executed, rejected, denied = proxy_counts(out / f"proxy-{device}.log")
        assert executed == len(own), device
        # What reached the proxy of the flood: at most FORWARD_COMMANDS_HZ a second of it.
        assert 0 < rejected + denied <= FORWARD_COMMANDS_HZ * (counts.seconds + 2), device
