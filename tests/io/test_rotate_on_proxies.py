"""rotate.yaml's finger gaiting executed on the embedded hand proxies (real processes): on the
kinematic hand every replaced finger is lifted along its planned joint-space path, put down with
a guarded move that senses its fingertip, and the turn goes on from the sensed grasp to 180°; on
the MuJoCo hand the simulated object really turns half a turn and is never dropped."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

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
    # After each placement the whole grasp grips again at the rebased sites before the turn
    # goes on, and the fingers settle under the grips before the plan is rebased again.
    cmd_messages = list(log.topic("/hw/hand/cmd"))
    reply_times = [m.log_time_ns for m in log.topic("/hw/hand/reply")]
    for k, c in enumerate(commands[:-2]):
        if not (c["op"] == "grasp" and c.get("guarded") and len(c["fingers"]) == 1):
            continue
        regrip = commands[k + 1]
        assert regrip["op"] == "grasp"
        assert not regrip.get("guarded")
        assert {f["name"] for f in regrip["fingers"]} == {"index", "middle", "ring", "thumb"}
        assert all("force" in f for f in regrip["fingers"])
        assert cmd_messages[k + 2].log_time_ns - reply_times[k + 1] >= 0.25e9
    # The turn is monotone and ends at the target.
    angles = [v["angle_deg"] for v in log.values("actuation")]
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(angles))
    assert angles[-1] >= 180.0 - 1e-9


@pytest.mark.slow
@pytest.mark.alone  # real time on two cores: a parallel test's load changes the gait's timing
def test_rotate_completes_on_the_mujoco_hand_proxy(cache_dir: Path, tmp_path: Path) -> None:
    """The object really turns: measured from the simulated object pose the hand streamed (the
    MCAP's /hw/hand/state), independently of the run's own account."""
    out = tmp_path / "run"
    p = mansoc_run(
        CONFIGS / "rotate.yaml", out, "--hardware", "embedded", "--sim", "mujoco", cache=cache_dir
    )
    _, err = p.communicate(timeout=400)
    assert p.returncode == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert len(summary["actuation"]["replacements"]) >= 1
    log = read_run(out / "run.mcap")
    states = [m.data for m in log.topic("/hw/hand/state") if m.data.get("released")]
    assert len(states) > 1000
    positions = np.array([s["object_pose"]["position"] for s in states])
    rotations = Rotation.from_quat([s["object_pose"]["quaternion_xyzw"] for s in states])
    # The turn about the object's own axis, unwrapped over the samples (500 a second); the run
    # counted the samples it had when it ended, the file may hold a few more.
    relative = (rotations[0].inv() * rotations).as_matrix()
    turn = np.degrees(np.unwrap(np.arctan2(relative[:, 1, 0], relative[:, 0, 0])))
    assert abs(turn[-1]) >= 180.0
    np.testing.assert_allclose(turn[-1], summary["sensed"]["object_rotation_deg"], atol=0.5)
    # Never dropped: the height lost along gravity under 5 mm at every logged instant.
    config = yaml.safe_load((CONFIGS / "rotate.yaml").read_text())
    down = np.array(config["actuation"]["gravity"], dtype=float)
    loss = (positions - positions[0]) @ (down / np.linalg.norm(down))
    assert loss.max() < 5e-3
    assert not summary["sensed"]["dropped"]
