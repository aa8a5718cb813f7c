"""Actuation runs end to end: holding against gravity, envelope interrupts, safe aborts."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from mansoc import experiment
from mansoc.domain.equilibrium import cone_violation
from mansoc.experiment import RunResult
from mansoc.io.replay import read_run, story
from tests.conftest import CONFIGS


def run_config(cfg: dict, tmp_path: Path, name: str) -> RunResult:  # type: ignore[type-arg]
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    exp = experiment.load(path, progress=False)
    return experiment.run(
        exp, tmp_path / name, experiment.RunOptions(hardware="none", figure=False)
    )


def turning(**envelope: object) -> dict[str, object]:
    """An actuation section turning the object 180° with the hand under it (gravity +y)."""
    return {
        "motion": "rotate",
        "angle_deg": 180,
        "mass": 0.3,
        "gravity": [0, 9.81, 0],
        "min_grip": 0.5,
        "max_regrasps": 40,
        "envelope": {"min_index": 2.0e-4, **envelope},
    }


def run_shipped(name: str, tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    exp = experiment.load(CONFIGS / f"{name}.yaml", progress=False)
    out = tmp_path_factory.mktemp(name)
    return experiment.run(exp, out, experiment.RunOptions(hardware="none", figure=False))


@pytest.fixture(scope="module")
def hold(tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    return run_shipped("hold", tmp_path_factory)


def test_hold_completes_with_forces_in_the_cones(hold: RunResult) -> None:
    s = hold.summary
    assert s["status"] == "completed"
    assert hold.exit_code == 0
    assert s["actuation"]["steps"] == 100
    assert s["actuation"]["replacements"] == []
    log = read_run(hold.mcap)
    eqs = log.values("equilibrium")
    assert len(eqs) == 100
    weight = np.array([0.0, 0.0, -0.5 * 9.81])
    for eq in eqs:
        assert eq["feasible"]
        forces = np.array([c["force"] for c in eq["contacts"]])
        np.testing.assert_allclose(forces.sum(axis=0), -weight, atol=1e-6)  # holds the weight
        for c in eq["contacts"]:
            assert cone_violation(c["force"], c["normal"], 0.5) <= 1e-9  # inside its cone
            # ... and the default margin (10 % of μ) inside it: never on the cone's edge.
            assert cone_violation(c["force"], c["normal"], 0.9 * 0.5) <= 1e-9
            assert c["cone_margin"] >= 0.1 * 0.5 * c["normal_force"] - 1e-9
            assert c["normal_force"] >= 1.0 - 1e-9  # the minimum grip
        assert set(eq["torques"]) == {"index", "middle", "ring", "thumb"}
    switches = [sw["to"] for sw in s["attention_switches"]]
    assert switches == ["conditioning", None, "actuation", None]
    st = story(log)
    assert (st["status"], st["reason"]) == ("completed", s["reason"])


@pytest.fixture(scope="module")
def impossible(tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    """Turning the object with the thumb alone opposite three fingers bunched at one site: a
    finger leaves the envelope at once, and nothing can hold the object without it."""
    cfg = yaml.safe_load((CONFIGS / "hold.yaml").read_text())
    cfg["name"] = "impossible"
    cfg["task"] = {"robustness": [0.3, 0, 0.3, 0.3, 0.3, 0.3], "load": [0, -1, 0, 0, 0, 0]}
    cfg["actuation"] = turning()
    return run_config(cfg, tmp_path_factory.mktemp("impossible"), "impossible")


def test_an_envelope_violation_preempts_actuation(impossible: RunResult) -> None:
    s = impossible.summary
    switches = s["attention_switches"]
    to_cond = [sw for sw in switches if sw["from"] == "actuation" and sw["to"] == "conditioning"]
    assert len(to_cond) == 1
    sw = to_cond[0]
    assert sw["cause"].startswith("envelope violated: ")
    violators = [part.split(":")[0] for part in sw["cause"].split(": ", 1)[1].split("; ")]
    assert all(
        part.split(": ", 1)[1].startswith("weighted index")
        for part in sw["cause"].split(": ", 1)[1].split("; ")
    )
    assert 0 <= sw["latency_s"] < 0.5
    log = read_run(impossible.mcap)
    switch_msg = next(
        m
        for m in log.topic("/attention")
        if m.data["to"] == "conditioning" and m.data["from"] == "actuation"
    )
    commands = log.topic("/bb/actuation")
    assert commands
    assert all(m.log_time_ns < switch_msg.log_time_ns for m in commands)  # nothing after it
    # The violation is real: the last finger state before the switch has exactly the named
    # fingers below the bound.
    fingers = [m for m in log.topic("/bb/fingers") if m.log_time_ns <= switch_msg.log_time_ns][-1]
    below = [f["name"] for f in fingers.data["value"]["fingers"] if f["index"] < 2.0e-4]
    assert below == violators


def test_an_impossible_regrasp_aborts_safely(impossible: RunResult) -> None:
    s = impossible.summary
    assert s["status"] == "aborted"
    assert impossible.exit_code == 3
    log = read_run(impossible.mcap)
    # The finger to replace is the worst-conditioned violator.
    switch_msg = next(m for m in log.topic("/attention") if m.data["from"] == "actuation")
    fingers = [m for m in log.topic("/bb/fingers") if m.log_time_ns <= switch_msg.log_time_ns][-1]
    worst = min(fingers.data["value"]["fingers"], key=lambda f: f["index"])["name"]
    assert s["reason"] == (
        "regrasp impossible: no subset of the other contacts can hold the object while "
        f"{worst} is lifted"
    )
    assert log.complete
    st = story(log)
    assert (st["status"], st["reason"]) == (s["status"], s["reason"])
    # The object was never released: no regrasp began, the grasp is the one that held it.
    assert log.values("regrasp") == []
    assert s["actuation"]["replacements"] == []
    on_disk = json.loads(impossible.summary_path.read_text())
    assert on_disk["status"] == "aborted"


@pytest.fixture(scope="module")
def rotate(tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    return run_shipped("rotate", tmp_path_factory)


def test_rotate_turns_the_object_half_a_turn_by_finger_gaiting(rotate: RunResult) -> None:
    s = rotate.summary
    assert (s["status"], rotate.exit_code) == ("completed", 0)
    assert s["reason"] == "rotated the object by 180.0°"
    act = s["actuation"]
    assert act["angle_deg"] == pytest.approx(180.0)
    reps = act["replacements"]
    assert len(reps) >= 4
    assert {r["finger"] for r in reps} == {"index", "middle", "ring", "thumb"}  # thumb too
    log = read_run(rotate.mcap)
    assert log.complete
    commands = log.values("actuation")
    assert commands[-1]["angle_deg"] == pytest.approx(180.0)
    angles = [c["angle_deg"] for c in commands]
    assert angles == sorted(angles)  # the object only ever turns one way
    st = story(log)
    assert (st["status"], st["reason"]) == (s["status"], s["reason"])


def test_rotate_switches_attention_with_cause_and_latency(rotate: RunResult) -> None:
    s = rotate.summary
    switches = s["attention_switches"]
    interrupts = [sw for sw in switches if (sw["from"], sw["to"]) == ("actuation", "conditioning")]
    assert len(interrupts) >= 4
    assert all(sw["cause"] and 0 <= sw["latency_s"] < 0.5 for sw in switches)
    for a, b in itertools.pairwise(switches):
        if (a["from"], a["to"]) == ("actuation", "conditioning"):
            assert a["cause"].startswith("envelope violated: ")
            assert (b["from"], b["to"]) == ("conditioning", "actuation")
            assert b["cause"].startswith("reconditioned: ")
    for rep in s["actuation"]["replacements"]:  # each answers the violation that interrupted
        assert any(rep["cause"].split("(")[-1].rstrip(")") in sw["cause"] for sw in interrupts)
        assert rep["index_after"] >= 1.5e-4  # placed inside the envelope
    # No actuation command while Conditioning held the attention.
    log = read_run(rotate.mcap)
    windows, start = [], 0
    for m in log.topic("/attention"):
        if (m.data["from"], m.data["to"]) == ("actuation", "conditioning"):
            start = m.log_time_ns
        if (m.data["from"], m.data["to"]) == ("conditioning", "actuation"):
            windows.append((start, m.log_time_ns))
    assert len(windows) == len(interrupts)
    stamps = [m.log_time_ns for m in log.topic("/bb/actuation")]
    for t0, t1 in windows:
        assert not [t for t in stamps if t0 < t < t1]


def test_rotate_forces_stay_in_their_cones_and_held_subsets_pass(rotate: RunResult) -> None:
    from mansoc.domain.equilibrium import scaled_wrench
    from mansoc.domain.grasp import GraspObject
    from mansoc.domain.objects import Cylinder
    from mansoc.domain.task import Task
    from mansoc.society.agents.actuation import gravity_at

    cfg = yaml.safe_load((CONFIGS / "rotate.yaml").read_text())
    mu, mass, g0 = 1.0, 0.5, np.array(cfg["actuation"]["gravity"])
    tolerance = cfg["conditioning"]["tolerance"]
    obj = GraspObject.with_friction(Cylinder(0.0508), mu)
    error = cfg["task"].get("error", "distance")
    task = Task(np.array([0.0, 0.0, 0.2, 0.1, 0.1, 0.0]), np.zeros(6), error=error)
    log = read_run(rotate.mcap)
    commands = log.topic("/bb/actuation")

    def weight_at(t_ns: int) -> np.ndarray:
        angle = [m.data["value"]["angle_deg"] for m in commands if m.log_time_ns <= t_ns][-1]
        return mass * gravity_at(g0, np.radians(angle))

    # Every grip force of the whole grasp, at every control step.
    eqs = log.topic("/bb/equilibrium")
    assert len(eqs) == 180
    for m in eqs:
        eq = m.data["value"]
        assert eq["feasible"]
        forces = np.array([c["force"] for c in eq["contacts"]])
        np.testing.assert_allclose(forces.sum(axis=0), -weight_at(m.log_time_ns), atol=1e-6)
        for c in eq["contacts"]:
            assert cone_violation(c["force"], c["normal"], mu) <= 1e-9
            assert c["normal_force"] >= 0.5 - 1e-9
    # While a finger is off, the held subset alone: recomputed from the logged contacts.
    contacts = log.topic("/bb/contacts")
    regrasps = log.topic("/bb/regrasp")
    lifts = [m for m in regrasps if m.data["value"]["phase"] == "lift"]
    assert len(lifts) == len(rotate.summary["actuation"]["replacements"])
    for lift in lifts:
        r = lift.data["value"]
        place = next(
            m
            for m in regrasps
            if m.data["value"]["phase"] == "place" and m.data["value"]["number"] == r["number"]
        )
        during = [m for m in contacts if m.log_time_ns <= place.log_time_ns]
        before = [m for m in during if m.log_time_ns <= lift.log_time_ns][-1]
        assert r["contact"] not in r["held"]
        assert len(r["held"]) == 3
        held = [c for c in before.data["value"]["contacts"] if c["name"] in r["held"]]
        for m in during:  # the held contacts do not move while the finger is off
            if m.log_time_ns > lift.log_time_ns:
                now = {c["name"]: (c["u"], c["v"]) for c in m.data["value"]["contacts"]}
                assert all(now[c["name"]] == (c["u"], c["v"]) for c in held)
        cs = obj.contacts(np.array([c["u"] for c in held]), np.array([c["v"] for c in held]))
        assert cs.evaluate(task).error <= tolerance  # the robustness test
        weight = weight_at(lift.log_time_ns)
        assert cs.equilibrium(scaled_wrench(weight, np.zeros(3), 0.0508), 0.5).feasible
        forces = np.array([c["force"] for c in r["held_forces"]])
        np.testing.assert_allclose(forces.sum(axis=0), -weight, atol=1e-6)
        for c in r["held_forces"]:
            assert cone_violation(c["force"], c["normal"], mu) <= 1e-9
            assert c["normal_force"] >= 0.5 - 1e-9


def test_rotate_scene_shows_the_regrasp_sequence(rotate: RunResult) -> None:
    """In Foxglove: grip forces each step, the lifted finger amber and labelled with who holds."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    with rotate.mcap.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        scenes = [d for *_, d in reader.iter_decoded_messages(topics=["/scene"])]
    by_id = [{e.id: e for e in s.entities} for s in scenes]
    lifted = [s for s in by_id if "regrasp" in s and "lifted" in s["regrasp"].texts[0].text]
    reps = rotate.summary["actuation"]["replacements"]
    labels = {s["regrasp"].texts[0].text for s in lifted}
    assert labels == {
        f"regrasp {n}: {r['finger']} lifted, held by {', '.join(r['held'])}"
        for n, r in enumerate(reps, start=1)
    }
    for s in lifted:
        amber = [ln for ln in s["fingers"].lines if ln.color.g == pytest.approx(0.7)]
        assert len(amber) == 1  # the lifted finger, and only it
    grips = [s["grip_forces"] for s in by_id if "grip_forces" in s]
    assert grips
    assert all(len(g.arrows) == 4 for g in grips)


def test_the_result_table_tells_the_actuation(rotate: RunResult) -> None:
    from rich.console import Console

    from mansoc.io.console import print_summary

    console = Console(record=True, width=200)
    print_summary(rotate.summary, {}, console)
    text = console.export_text()
    reps = rotate.summary["actuation"]["replacements"]
    fingers = ", ".join(r["finger"] for r in reps)
    assert (
        f"rotate: turned 180.0° of 180°, {rotate.summary['actuation']['preemptions']} interrupts, "
        f"{len(reps)} finger replacements ({fingers})"
    ) in text
