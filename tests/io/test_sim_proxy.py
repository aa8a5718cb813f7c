"""The MuJoCo hand proxy with real processes: hold's grasp executed and held in physics, as
the MCAP records what the simulated hand sensed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mansoc.io.replay import read_run
from tests.conftest import CONFIGS
from tests.io.processes import mansoc_run

pytestmark = pytest.mark.usefixtures("workspace")


def _hold_on_mujoco(tmp_path: Path, seconds: float, extra: str = "") -> Path:
    cfg = (CONFIGS / "hold.yaml").read_text()
    cfg = cfg.replace("steps: 100\n", f"steps: 100\n  duration_s: {seconds}\n").replace(
        "hardware: none", "hardware: embedded\nsimulation: mujoco"
    )
    assert "simulation: mujoco" in cfg
    assert "duration_s" in cfg
    path = tmp_path / "hold_mujoco.yaml"
    path.write_text(cfg + extra)
    return path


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
    # 10 s of the hand's time: the simulated hand keeps real time only as far as the two cores
    # let it beside a hold loop that runs flat out (9.94 s of it in 10.5 s was seen), so the run
    # holds for 12 s.
    p = mansoc_run(_hold_on_mujoco(tmp_path, 12.0), out, cache=cache_dir)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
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
    log = read_run(out / "run.mcap")
    states = [m.data for m in log.topic("/hw/hand/state")]
    assert all(s.get("simulation") == "mujoco" for s in states if s.get("object"))
    held = [s for s in states if s.get("released")]
    assert held, "the fixture never let the object go"
    start = held[0]
    assert held[-1]["sim_time"] - start["sim_time"] >= 10.0  # held 10 s of simulated time
    p0 = np.array(start["object_pose"]["position"])
    q0 = np.array(start["object_pose"]["quaternion_xyzw"])
    mu = 0.5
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


@pytest.mark.slow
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
