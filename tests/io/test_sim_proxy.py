"""The MuJoCo hand proxy with real processes: hold's grasp executed and held in physics, as
the MCAP records what the simulated hand sensed."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from mansoc.domain.geometry import Transform
from mansoc.io.bus import BusConfig, free_port, open_session, request_json
from mansoc.io.execution import Placement, val_for_hand_frame
from mansoc.io.replay import read_run
from tests.conftest import CONFIGS
from tests.io.processes import mansoc, mansoc_run, stop

pytestmark = pytest.mark.usefixtures("workspace")


def _on_mujoco(tmp_path: Path, stem: str, seconds: float, extra: str = "") -> Path:
    """The shipped ``stem`` held ``seconds`` on the embedded MuJoCo hand (its object's file,
    if any, named from the configs)."""
    cfg = (CONFIGS / f"{stem}.yaml").read_text()
    cfg = (
        cfg.replace("steps: 100\n", f"steps: 100\n  duration_s: {seconds}\n")
        .replace("hardware: none", "hardware: embedded\nsimulation: mujoco")
        .replace("file: objects/", f"file: {CONFIGS / 'objects'}/")
    )
    assert "simulation: mujoco" in cfg
    assert "duration_s" in cfg
    path = tmp_path / f"{stem}_mujoco.yaml"
    path.write_text(cfg + extra)
    return path


def _hold_on_mujoco(tmp_path: Path, seconds: float, extra: str = "") -> Path:
    return _on_mujoco(tmp_path, "hold", seconds, extra)


def _holds_ten_seconds(out: Path, mu: float) -> None:
    """The run held its object: completed with four contacts made, and over 10 s of simulated
    time from the release no sample drifts 1 mm or turns 1°, and every contact stays, inside
    its friction cone — the summary's account agreeing."""
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    sensed = summary["sensed"]  # the summary's account agrees with the samples below
    assert sensed["object_drift_mm"] < 1.0
    assert abs(sensed["object_rotation_deg"]) < 1.0
    assert sensed["height_loss_mm"] < 1.0
    assert sensed["dropped"] is False
    assert sensed["max_cone_ratio"] <= 1.001
    assert summary["hardware"]["execution"]["contacts_made"] == 4
    _sensed_drawn(out / "run.mcap")
    states = [m.data for m in read_run(out / "run.mcap").topic("/hw/hand/state")]
    assert all(s.get("simulation") == "mujoco" for s in states if s.get("object"))
    held = [s for s in states if s.get("released")]
    assert held, "the fixture never let the object go"
    start = held[0]
    assert held[-1]["sim_time"] - start["sim_time"] >= 10.0  # held 10 s of simulated time
    p0 = np.array(start["object_pose"]["position"])
    q0 = np.array(start["object_pose"]["quaternion_xyzw"])
    for s in held:
        pose = s["object_pose"]
        assert np.linalg.norm(np.array(pose["position"]) - p0) < 1e-3  # drift under 1 mm
        turn = 2 * np.degrees(np.arccos(min(1.0, abs(float(np.dot(pose["quaternion_xyzw"], q0))))))
        assert turn < 1.0
        for name, touch in s["touch"].items():
            assert touch is not None, f"{name} lost its contact at {s['sim_time']:.3f} s"
            force, normal = np.array(touch["force"]), np.array(touch["normal"])
            fn = float(force @ normal)
            ft = float(np.linalg.norm(force - fn * normal))
            assert ft <= mu * fn * 1.001 + 1e-6, (name, s["sim_time"], ft, fn)


def _sensed_drawn(mcap: Path) -> None:
    """The 3-D scene shows what was sensed beside the plan: the sensed object's own frame in
    /tf, and the sensed contact forces (four arrows) in /scene."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    frames: set[str] = set()
    last_sensed = None
    with mcap.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(topics=["/scene", "/tf"]):
            if channel.topic == "/tf":
                frames |= {t.child_frame_id for t in msg.transforms}
            else:
                found = [e for e in msg.entities if e.id == "sensed"]
                if found:
                    last_sensed = found[0]
    assert "object_sensed" in frames
    assert last_sensed is not None
    assert len(last_sensed.arrows) == 4


@pytest.mark.slow
def test_hold_holds_the_object_in_physics(cache_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    # 10.5 s of the hand's time from the first control step (a hold's duration is the simulated
    # hand's clock, which may run behind the wall's), 10 s of it from the release.
    p = mansoc_run(_hold_on_mujoco(tmp_path, 10.5), out, cache=cache_dir)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    _holds_ten_seconds(out, 0.5)


@pytest.mark.slow
def test_the_mug_holds_in_physics(cache_dir: Path, tmp_path: Path) -> None:
    """configs/mesh_mug_hold.yaml on the MuJoCo hand: the mug, a mesh, is its convex parts
    there, and its grasp holds it as the cylinder's does."""
    out = tmp_path / "run"
    p = mansoc_run(_on_mujoco(tmp_path, "mesh_mug_hold", 10.5), out, cache=cache_dir)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    _holds_ten_seconds(out, 0.5)


@pytest.mark.slow
@pytest.mark.alone  # 50 ms of the wall clock: a parallel test's load slows the simulation
def test_a_slip_trips_the_envelope_and_the_run_stops_safely(
    cache_dir: Path, tmp_path: Path
) -> None:
    """Planned with μ 0.5, simulated with 0.3: the object starts to slide; the envelope trips on
    the sensed slip within 50 ms, the attention goes to Conditioning with that cause, and the
    run aborts (exit 3) with every finger still on the object — nothing is lifted, the object
    is not dropped."""
    out = tmp_path / "run"
    p = mansoc_run(_hold_on_mujoco(tmp_path, 10.5, "sim_friction: 0.3\n"), out, cache=cache_dir)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 3, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "aborted"
    assert "sensed slip" in summary["reason"]
    assert "none lifted" in summary["reason"]
    log = read_run(out / "run.mcap")
    trips = [m for m in log.topic("/attention") if "sensed slip" in (m.data.get("cause") or "")]
    assert len(trips) == 1
    assert trips[0].data["to"] == "conditioning"
    held = [m for m in log.topic("/hw/hand/state") if m.data.get("released")]
    # The onset: the first sample whose speed is past the hold's own (under 5 mm/s, even as
    # the fixture lets go): the trip follows within 50 ms.
    onset = next(m for m in held if np.linalg.norm(m.data["object_twist"][:3]) > 0.005)
    assert (trips[0].log_time_ns - onset.log_time_ns) / 1e9 < 0.05
    assert log.values("regrasp") == []  # no finger lifted
    slips = [m.data for m in log.topic("/log") if m.data["message"].startswith("sensed: ")]
    assert slips
    assert slips[0]["level"] == "warning"
    assert "slip" in slips[0]["message"]
    sensed = summary["sensed"]
    assert sensed["dropped"] is False
    assert sensed["height_loss_mm"] < 5.0


def _status(session: zenoh.Session, device: str, wait_s: float = 20.0) -> dict[str, Any]:
    deadline = time.monotonic() + wait_s
    while True:
        try:
            return request_json(session, f"mansoc/hw/{device}/cmd", {"op": "status"}, 1.0)["state"]
        except Exception:
            assert time.monotonic() < deadline, f"the {device} proxy did not come up"


def test_the_palm_follows_the_arm_proxy(cache_dir: Path) -> None:
    """The arm proxy and the MuJoCo hand proxy, real processes on one bus: told where the
    object and the hand sit on the arm, the simulated palm goes where the arm's state puts the
    hand — here 2 cm up and 15° about the object's axis when the arm moves so."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    session = open_session(BusConfig(listen=(ep,)))  # a peer, as a run's own session is
    arm = mansoc("proxy", "arm", "--connect", ep, cache=cache_dir)
    hand = mansoc("proxy", "hand", "--connect", ep, "--sim", "mujoco", cache=cache_dir)
    try:
        _status(session, "arm")
        _status(session, "hand")
        start = Transform.from_xyz_rpy((-0.12, -0.08, 0.0), (90, 0, 90), degrees=True)
        tool = Transform.from_xyz_rpy((0.0, 0.0, 0.1), (0, 0, 0))
        where = Placement.default(start, tool)  # the arm at its ready posture holds it there
        built = request_json(
            session,
            "mansoc/hw/hand/cmd",
            {
                "op": "object",
                "shape": "cylinder",
                "radius": 0.0508,
                "length": 0.3,
                "hand_frame": start.to_json(),
                "arm": {
                    "object_in_world": where.object_in_world.to_json(),
                    "hand_on_flange": where.hand_on_flange.to_json(),
                },
            },
        )
        assert built["ok"], built
        tips = {f["name"]: np.array(f["tip"]) for f in _status(session, "hand")["fingers"]}
        goal = Transform.from_xyz_rpy((0.0, 0.0, 0.02), (0, 0, 15), degrees=True) @ start
        moved = request_json(
            session, "mansoc/hw/arm/cmd", {"op": "move", "val": val_for_hand_frame(where, goal)}
        )
        assert moved["ok"], moved
        deadline = time.monotonic() + 10.0
        while True:
            state = _status(session, "hand")
            assert state["palm_follows_arm"] is True
            palm = state["palm_pose"]
            at = Transform.from_quaternion(palm["quaternion_xyzw"], palm["position"])
            gap = float(np.linalg.norm(at.translation - goal.translation))
            cos = (np.trace(at.rotation.T @ goal.rotation) - 1) / 2
            turn = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
            if gap < 2e-4 and turn < 0.05:
                break
            assert time.monotonic() < deadline, (gap, turn)
            time.sleep(0.05)
        # The fingers came along: their tips, in the hand's frame, are where they were.
        for f in state["fingers"]:
            np.testing.assert_allclose(f["tip"], tips[f["name"]], atol=1e-3)
    finally:
        for p in (arm, hand):
            p.terminate()
        stop(arm, hand)
        session.close()
