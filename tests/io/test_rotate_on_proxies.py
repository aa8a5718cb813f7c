"""rotate.yaml's finger gaiting executed on the embedded kinematic hand proxy (real processes):
every replaced finger is lifted along its planned joint-space path, put down with a guarded
move that senses its fingertip, and the turn goes on from the sensed grasp to 180°."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest

from mansoc.io.replay import read_run
from tests.conftest import CONFIGS
from tests.io.processes import mansoc_run

pytestmark = pytest.mark.usefixtures("workspace")


@pytest.mark.slow
def test_rotate_completes_on_the_kinematic_hand_proxy(cache_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    p = mansoc_run(CONFIGS / "rotate.yaml", out, "--hardware", "embedded", cache=cache_dir)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["actuation"]["angle_deg"] >= 180.0 - 1e-9
    replacements = summary["actuation"]["replacements"]
    assert len(replacements) >= 1
    assert {r["finger"] for r in replacements} >= {"index", "middle", "ring", "thumb"}
    assert summary["hardware"]["execution"]["contacts_made"] == 4
    log = read_run(out / "run.mcap")
    commands = [m.data for m in log.topic("/hw/hand/cmd")]
    replies = [m.data for m in log.topic("/hw/hand/reply")]
    assert len(commands) == len(replies)
    # Each replacement: the lifted finger alone moved in joint space (its path), then put down
    # by a guarded move from the path's standoff that sensed its fingertip.
    placed = [
        (c, r)
        for c, r in zip(commands, replies, strict=True)
        if c["op"] == "grasp" and c.get("guarded") and len(c["fingers"]) == 1
    ]
    assert len(placed) == len(replacements)
    for (c, r), rep in zip(placed, replacements, strict=True):
        assert c["fingers"][0]["name"] == rep["finger"]
        assert c["fingers"][0]["standoff"] > 0
        assert r["ok"]
        assert r["fingers"][0]["contact"] == "tip"
    for a, b in itertools.pairwise(commands):
        if b["op"] == "grasp" and b.get("guarded") and len(b["fingers"]) == 1:
            assert a["op"] == "preshape"
            assert list(a["postures"]) == [b["fingers"][0]["name"]]
    # The turn is monotone and ends at the target.
    angles = [v["angle_deg"] for v in log.values("actuation")]
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(angles))
    assert angles[-1] >= 180.0 - 1e-9
