"""End to end: conditioning runs of the shipped experiments, their files and their MCAP logs."""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
import yaml
from mcap.reader import make_reader

from mansoc import experiment
from mansoc.experiment import RunResult
from mansoc.io.replay import read_run, story
from tests.conftest import CONFIGS, slow_fig10

SHIPPED = sorted(CONFIGS.glob("*.yaml"))


@pytest.fixture(scope="session")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, RunResult]:
    out = tmp_path_factory.mktemp("runs")
    results = {}
    for path in SHIPPED:
        exp = experiment.load(path, progress=False)
        results[path.stem] = experiment.run(
            exp, out / path.stem, experiment.RunOptions(hardware="none")
        )
    return results


# Each shipped config's outcome without hardware: its status, and the least share of its
# starting task error the run removes (error_final <= (1 - share) * error_initial), a little
# under what it does on every machine (tests/test_portability.py).
OUTCOMES: dict[str, tuple[str, float]] = {
    "antipodal": ("converged", 0.0),  # rank 5: no move of the pair improves it (2.0 stays)
    "edge_of_reach": ("converged", 0.97),  # 0.914 -> 0.0181
    "fig10_four_fingers": ("converged", 0.98),  # 0.914 -> 0.0097
    "fig4_single_contact": ("converged", 0.04),  # 10.17 -> 9.667: one contact, to +y
    "fig5_two_sites": ("converged", 0.75),  # 8.55 -> 2.0
    "fig6_index_isotropic": ("converged", 0.0),  # the finger conditions; the error is at 9.667
    "fig7_index_load": ("converged", 0.035),  # 10.06 -> 9.667
    "fig8_index_thumb": ("converged", 0.64),  # 5.67 -> 2.0
    "fig9_two_fingers_3d": ("converged", 0.69),  # 6.66 -> 2.0
    "hold": ("completed", 0.999),  # 0.0771 -> 2e-10
    "mesh_bottle": ("converged", 0.9),  # 1.40 -> 0.130
    "mesh_box": ("converged", 0.9),  # 1.14 -> 0.0488
    "mesh_box_pair": ("converged", 0.7),  # 7.10 -> 2.0
    "mesh_cylinder": ("converged", 0.75),  # 8.55 -> 2.0
    "mesh_cylinder_hand": ("converged", 0.98),  # 0.914 -> 0.0097
    "mesh_mug": ("converged", 0.99),  # 5.56 -> 0.0051
    "mesh_mug_hold": ("completed", 0.999),  # 0.058 -> 0
    "mesh_tool": ("converged", 0.98),  # 6.49 -> 0.0238
    "rotate": ("completed", 0.0),  # starts where the task holds (error 3e-32)
    "triple_120": ("converged", 0.005),  # 0.1359 -> 0.1352
}


def test_every_shipped_config_has_an_expected_outcome() -> None:
    assert sorted(OUTCOMES) == [p.stem for p in SHIPPED]


@pytest.mark.parametrize("stem", [p.stem for p in SHIPPED])
def test_every_shipped_config_runs(runs: dict[str, RunResult], stem: str) -> None:
    r = runs[stem]
    s = r.summary
    status, share = OUTCOMES[stem]
    assert r.exit_code == 0
    assert s["status"] == status, s["reason"]
    assert s["error_final"] <= (1.0 - share) * s["error_initial"] + 1e-12
    for f in (r.mcap, r.summary_path, r.figure):
        assert f is not None
        assert f.stat().st_size > 0
    on_disk = json.loads(r.summary_path.read_text())
    for key in [
        "status",
        "reason",
        "iterations",
        "wall_s",
        "conditioning_s",
        "error_initial",
        "error_final",
        "epsilon_final",
        "rank_final",
        "contacts",
        "hand_frame",
        "fingers",
        "attention_switches",
        "messages_logged",
    ]:
        assert key in on_disk
    assert on_disk["attention_switches"][0]["to"] == "conditioning"
    for sw in on_disk["attention_switches"]:
        assert sw["latency_s"] >= 0
        assert sw["cause"]
    # Every planned grasp with a hand is one the arm executes (docs/conventions.md, PUMA 560).
    if s["hand_frame"] is not None:
        arm = s["arm"]
        assert arm["reaches"]
        assert arm["joint_margin_deg"] >= arm["required_margin_deg"]


def test_fig4_ends_at_the_plus_y_point(runs: dict[str, RunResult]) -> None:
    c = runs["fig4_single_contact"].summary["contacts"][0]
    assert math.degrees(c["u"]) == pytest.approx(90.0, abs=0.5)
    assert c["position"] == pytest.approx([0.0, 0.0508, 0.0], abs=5e-4)
    assert c["normal"] == pytest.approx([0.0, -1.0, 0.0], abs=1e-2)


@pytest.mark.parametrize(
    ("u_deg", "v"), [(2, 0.0), (45, 0.0), (135, 0.0), (178, 0.0), (10, 0.0254), (170, -0.0254)]
)
def test_fig4_from_anywhere_on_the_plus_y_half(tmp_path: Path, u_deg: float, v: float) -> None:
    """Also from off the middle: the contact comes down the valley in v and along the plateau
    in u (it once zigzagged across the valley for 500 iterations: docs/society.md)."""
    cfg = yaml.safe_load((CONFIGS / "fig4_single_contact.yaml").read_text())
    cfg["contacts"][0]["start"] = {"u_deg": u_deg, "v": v}
    path = tmp_path / "fig4_variant.yaml"
    path.write_text(yaml.safe_dump(cfg))
    r = experiment.run(
        experiment.load(path, progress=False), tmp_path / "out", experiment.RunOptions(figure=False)
    )
    assert math.degrees(r.summary["contacts"][0]["u"]) == pytest.approx(90.0, abs=0.5)
    assert r.summary["error_final"] == pytest.approx(29 / 3, abs=1e-6)


def test_fig6_keeps_the_contact_and_the_hand_complies(runs: dict[str, RunResult]) -> None:
    """The object cannot improve, so the contact stays; the hand frame moves while its
    compliance score (the distance error of the finger's weighted capability) only improves."""
    run = runs["fig6_index_isotropic"]
    s = run.summary
    start = experiment.evaluate(
        experiment.load(CONFIGS / "fig6_index_isotropic.yaml", progress=False)
    )
    c0, c1 = start["contacts"][0], s["contacts"][0]
    assert (c1["u"], c1["v"]) == pytest.approx((c0["u"], c0["v"]), abs=1e-12)
    assert s["hand_frame"]["position"] != pytest.approx(
        yaml.safe_load((CONFIGS / "fig6_index_isotropic.yaml").read_text())["hand"]["frame"][
            "position"
        ]
    )
    scores = [v["score"] for v in read_run(run.mcap).values("hand_score") if v["phase"] == "comply"]
    assert len(scores) > 10
    assert all(b >= a for a, b in itertools.pairwise(scores))
    assert scores[-1] > scores[0] + 0.1
    assert s["fingers"][0]["reachable"]
    assert s["fingers"][0]["index"] > 0


def test_fig6_under_the_paper_formula_conditions_the_finger(tmp_path: Path) -> None:
    """With the paper's formula the hand frame migrates to where the index finger is more
    isotropically conditioned, as the paper's Figure 6 shows."""
    cfg = yaml.safe_load((CONFIGS / "fig6_index_isotropic.yaml").read_text())
    cfg["task"]["error"] = "paper"
    path = tmp_path / "fig6_paper.yaml"
    path.write_text(yaml.safe_dump(cfg))
    exp = experiment.load(path, progress=False)
    start = experiment.evaluate(exp)
    r = experiment.run(exp, tmp_path / "out", experiment.RunOptions(hardware="none", figure=False))
    assert r.summary["status"] == "converged"
    assert r.summary["fingers"][0]["index"] > start["fingers"][0]["index"] * 1.02


def test_fig10_ends_with_all_four_fingers_reaching(runs: dict[str, RunResult]) -> None:
    s = runs["fig10_four_fingers"].summary
    assert [f["name"] for f in s["fingers"]] == ["index", "middle", "ring", "thumb"]
    assert all(f["reachable"] and f["index"] > 0 for f in s["fingers"])
    assert s["rank_final"] == 6


@pytest.mark.parametrize("stem", ["fig9_two_fingers_3d", "fig10_four_fingers"])
def test_hand_pattern_moves_are_taken_and_labelled(tmp_path: Path, stem: str) -> None:
    """With the option the Hand Prerogative takes pattern moves (labelled for what they were)
    and the agent still converges; without it, none. (Which compliance each ends on is the
    local search's: the hand's path changes which local minimum the object reaches.)"""
    outcomes = {}
    for pattern in (False, True):
        cfg = yaml.safe_load((CONFIGS / f"{stem}.yaml").read_text())
        cfg["conditioning"]["hand_pattern_moves"] = pattern
        path = tmp_path / f"{stem}_{pattern}.yaml"
        path.write_text(yaml.safe_dump(cfg))
        exp = experiment.load(path, progress=False)
        labels: list[str] = []

        def seen(entry: Any, labels: list[str] = labels) -> None:
            if entry.key == "hand_frame":
                labels.append(entry.value.displacement)

        outcome, _ = experiment.condition(exp, on_write=seen)
        outcomes[pattern] = (outcome, labels)
    plain, pattern = outcomes[False], outcomes[True]
    assert pattern[0].status == plain[0].status == "converged"
    assert not any(" x" in label or "gradient" in label for label in plain[1])
    assert any(" x" in label for label in pattern[1])  # the pattern moves were taken


def _json_messages(path: Path) -> list[tuple[str, dict[str, Any], Any]]:
    out = []
    with path.open("rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding == "json":
                assert schema is not None
                assert schema.encoding == "jsonschema"
                out.append((channel.topic, json.loads(schema.data), json.loads(message.data)))
    return out


@pytest.mark.parametrize("stem", ["fig4_single_contact", "fig10_four_fingers"])
def test_mcap_messages_validate_against_their_schemas(
    runs: dict[str, RunResult], stem: str
) -> None:
    msgs = _json_messages(runs[stem].mcap)
    topics = {t for t, _, _ in msgs}
    assert {
        "/bb/task_error",
        "/bb/contacts",
        "/bb/phase",
        "/attention",
        "/summary",
        "/log",
    } <= topics
    if stem == "fig10_four_fingers":
        assert {"/bb/fingers", "/bb/hand_frame", "/agent/hand", "/agent/object"} <= topics
    validators: dict[str, Any] = {}
    for topic, schema, payload in msgs:
        if topic not in validators:
            jsonschema.Draft202012Validator.check_schema(schema)
            validators[topic] = jsonschema.Draft202012Validator(schema)
        validators[topic].validate(payload)
    with runs[stem].mcap.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.name for s in summary.schemas.values()}
        assert {"foxglove.SceneUpdate", "foxglove.FrameTransforms"} <= schemas
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert "yaml" in meta["experiment"]
    assert yaml.safe_load(meta["experiment"]["yaml"])["name"] == stem


@pytest.mark.parametrize("stem", ["fig5_two_sites", "fig10_four_fingers"])
def test_replay_story_agrees_with_the_summary(runs: dict[str, RunResult], stem: str) -> None:
    s = runs[stem].summary
    st = story(read_run(runs[stem].mcap))
    assert st["complete"]
    for key in ("status", "reason", "iterations", "error_final", "rank_final", "epsilon_final"):
        assert st[key] == s[key], key
    assert st["error_initial"] == pytest.approx(s["error_initial"])
    assert len(st["attention_switches"]) == len(s["attention_switches"])
    assert [c["u"] for c in st["contacts"]] == [c["u"] for c in s["contacts"]]
    assert st["messages"] == s["messages_logged"]


def _cli(*args: str, cache: Path, cwd: Path | None = None) -> subprocess.Popen[str]:
    env = {**os.environ, "MANSOC_CACHE_DIR": str(cache)}
    return subprocess.Popen(
        [sys.executable, "-m", "mansoc.cli", *args],
        env=env,
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_cli_run_replay_and_plot(cache_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    p = _cli("run", str(CONFIGS / "fig5_two_sites.yaml"), "--out", str(out), cache=cache_dir)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 0, stderr
    assert "converged" in stdout
    assert str(out / "run.mcap") in stdout
    p = _cli("replay", str(out / "run.mcap"), "--json", cache=cache_dir)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 0, stderr
    st = json.loads(stdout)
    assert st["status"] == json.loads((out / "summary.json").read_text())["status"]
    p = _cli("plot", str(out / "run.mcap"), "-o", str(tmp_path / "again.png"), cache=cache_dir)
    p.communicate(timeout=60)
    assert p.returncode == 0
    assert (tmp_path / "again.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_config_leaves_no_output_directory(cache_dir: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "name: bad\nobject: {shape: cylinder, radius: -1, friction: 0.5}\ncontacts: []\n"
    )
    p = _cli("run", str(bad), "--out", str(tmp_path / "out"), cache=cache_dir)
    _, stderr = p.communicate(timeout=60)
    assert p.returncode == 2
    assert len(stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_sigkill_keeps_everything_older_than_one_second(
    cache_dir: Path, tmp_path: Path, workspace: object
) -> None:
    """Kill a long run mid-way: the file reads back, contiguous, up to its last second."""
    path = slow_fig10(tmp_path, "none")
    out = tmp_path / "out"
    p = _cli("run", str(path), "--out", str(out), "-q", cache=cache_dir)
    mcap = out / "run.mcap"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not mcap.exists() or mcap.stat().st_size < 20_000):
        time.sleep(0.05)
    time.sleep(1.5)
    assert p.poll() is None, "the run ended before it could be killed"
    killed_at_ns = time.time_ns()
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=10)
    log = read_run(mcap)
    assert not log.complete
    by_topic: dict[str, list[int]] = {}
    for m in log.messages:
        by_topic.setdefault(m.topic, []).append(m.sequence)
    for topic, seqs in by_topic.items():  # nothing missing before the damage, on any channel
        assert seqs == list(range(1, len(seqs) + 1)), topic
    assert log.messages[-1].log_time_ns >= killed_at_ns - 1_000_000_000
    assert log.metadata["experiment"]["name"] == "fig10_four_fingers"
    assert not (out / "summary.json").exists()


def test_an_agent_exception_fails_the_run_cleanly(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Fault injection: the Object Prerogative raises on its third step."""
    from mansoc.society.agents.object import ObjectPrerogative

    original = ObjectPrerogative.handle
    calls = {"n": 0}

    async def flaky(self: ObjectPrerogative, request: int) -> Any:
        calls["n"] += 1
        if calls["n"] == 3:
            raise ZeroDivisionError("injected fault")
        return await original(self, request)

    monkeypatch.setattr(ObjectPrerogative, "handle", flaky)
    exp = experiment.load(CONFIGS / "fig5_two_sites.yaml", progress=False)
    r = experiment.run(exp, tmp_path / "out", experiment.RunOptions(figure=False))
    assert r.summary["status"] == "failed"
    assert "injected fault" in r.summary["reason"]
    assert r.exit_code == 1
    log = read_run(r.mcap)
    assert log.complete
    errors = [m.data for m in log.topic("/log") if m.data["level"] == "error"]
    assert len(errors) == 1
    assert "ZeroDivisionError: injected fault" in errors[0]["traceback"]
    assert story(log)["status"] == "failed"
    statuses = [m.data for m in log.topic("/agent/object")]
    assert statuses[-1]["state"] == "failed"
    assert statuses[-1]["last_error"] == "ZeroDivisionError: injected fault"


def test_foxglove_scene_decodes_with_the_protobuf_schemas(runs: dict[str, RunResult]) -> None:
    """/scene and /tf decode with their own schemas (as Foxglove does) and show the grasp."""
    from mcap_protobuf.decoder import DecoderFactory

    r = runs["fig10_four_fingers"]
    scenes, tfs = [], []
    with r.mcap.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages(topics=["/scene", "/tf"]):
            (scenes if channel.topic == "/scene" else tfs).append(decoded)
    assert scenes
    assert tfs
    last = {e.id: e for e in scenes[-1].entities}
    assert set(last) == {"object", "contacts", "friction_cones", "fingers", "palm"}
    assert last["object"].cylinders[0].size.x == pytest.approx(2 * 0.0508)
    assert len(last["contacts"].spheres) == 4
    assert len(last["contacts"].arrows) == 4
    assert len(last["friction_cones"].cylinders) == 4
    assert last["friction_cones"].cylinders[0].bottom_scale == 0.0  # a cone, apex at the contact
    assert len(last["fingers"].lines) == 4
    tips = [list(line.points)[-1] for line in last["fingers"].lines]
    for tip, contact in zip(tips, r.summary["contacts"], strict=True):
        # Each fingertip sits on the virtual object, clearance (3 mm) out from its contact.
        gap = np.linalg.norm(np.array([tip.x, tip.y, tip.z]) - np.array(contact["position"]))
        assert gap == pytest.approx(0.003, abs=1e-5)
    hand = next(t for t in tfs[-1].transforms if t.child_frame_id == "hand")
    assert [hand.translation.x, hand.translation.y, hand.translation.z] == pytest.approx(
        r.summary["hand_frame"]["position"]
    )


def test_a_file_cut_anywhere_reads_up_to_the_cut(
    runs: dict[str, RunResult], tmp_path: Path
) -> None:
    """A killed run's MCAP ends wherever the kill fell, even inside a record header: reading it
    never fails with anything but ReplayError (nothing readable at all), and what it yields is a
    prefix of the complete file's messages."""
    from mansoc.io.replay import ReplayError

    data = runs["fig5_two_sites"].mcap.read_bytes()
    full = read_run(runs["fig5_two_sites"].mcap)
    assert full.complete
    cut = tmp_path / "cut.mcap"
    offsets = sorted({*range(0, len(data), max(1, len(data) // 150)), *range(1, 64), len(data) - 1})
    readable = 0
    for n in offsets:
        cut.write_bytes(data[:n])
        try:
            log = read_run(cut)
        except ReplayError:
            continue
        readable += 1
        assert not log.complete
        assert [m.data for m in log.messages] == [
            m.data for m in full.messages[: len(log.messages)]
        ]
    assert readable >= 100
