"""The live view in Foxglove, with real processes: ``mansoc run --foxglove`` and ``mansoc replay
--foxglove`` serve a WebSocket client speaking ``foxglove.websocket.v1``."""

from __future__ import annotations

import json
import signal
import socket
import time
from pathlib import Path

import pytest

from mansoc.io.bus import free_port
from mansoc.io.replay import read_run
from tests.conftest import CONFIGS
from tests.io.foxglove_client import FoxgloveClient
from tests.io.processes import mansoc, mansoc_run

pytestmark = pytest.mark.usefixtures("workspace")

ROOT = Path(__file__).resolve().parents[2]
FIG4 = CONFIGS / "fig4_single_contact.yaml"


def _contact_points(scene: object) -> list[tuple[float, float, float]]:
    entity = next(e for e in scene.entities if e.id == "contacts")  # type: ignore[attr-defined]
    return [(s.pose.position.x, s.pose.position.y, s.pose.position.z) for s in entity.spheres]


def test_a_viewer_sees_the_contacts_move_while_fig4_runs(cache_dir: Path, tmp_path: Path) -> None:
    port = free_port()
    out = tmp_path / "run"
    run = mansoc_run(FIG4, out, "--foxglove", str(port), cache=cache_dir)
    client = FoxgloveClient(f"ws://127.0.0.1:{port}")
    try:
        client.wait_for(["/scene", "/tf"])
        client.subscribe(["/scene", "/tf"])
        scenes: list[tuple[list[tuple[float, float, float]], bool]] = []
        tfs = 0
        while (got := client.receive(timeout=60)) is not None:
            if got.topic == "/scene":
                scene = client.decode("/scene", got.data)
                running = run.poll() is None and not (out / "summary.json").exists()
                if any(e.id == "contacts" for e in scene.entities):
                    scenes.append((_contact_points(scene), running))
            else:
                tfs += 1
        # JSON channels come with their JSON Schemas, as in the MCAP file.
        task_error = client.channels.get("/bb/task_error")
    finally:
        client.close()
    _, err = run.communicate(timeout=60)
    assert run.returncode == 0, err
    assert "live view on ws://localhost:" in err
    assert tfs > 0
    during = [points for points, running in scenes if running]
    # Paced at 30 Hz for the viewer, fig4's 20 iterations are many frames, the contact moving.
    assert len(during) >= 5, scenes
    assert len(set(map(tuple, during))) >= 3
    final = json.loads((out / "summary.json").read_text())["contacts"][0]["position"]
    assert scenes[-1][0][0] == pytest.approx(tuple(final), abs=1e-9)
    assert scenes[0][0][0] != pytest.approx(tuple(final), abs=1e-3)  # it did travel
    assert task_error is not None
    assert task_error["encoding"] == "json"
    assert task_error["schemaEncoding"] == "jsonschema"
    assert json.loads(task_error["schema"])["title"] == "mansoc.bb.task_error"


def test_a_replay_is_served_to_a_viewer(cache_dir: Path, tmp_path: Path) -> None:
    from mansoc import experiment

    exp = experiment.load(CONFIGS / "fig5_two_sites.yaml", progress=False)
    r = experiment.run(exp, tmp_path / "run", experiment.RunOptions(hardware="none", figure=False))
    recorded = len(read_run(r.mcap).topic("/scene"))
    port = free_port()
    rep = mansoc("replay", str(r.mcap), "--foxglove", str(port), "--speed", "5",
                 cache=cache_dir)  # fmt: skip
    client = FoxgloveClient(f"ws://127.0.0.1:{port}", subprotocols=("foxglove.sdk.v1",))
    try:
        client.wait_for(["/scene", "/summary"])
        client.subscribe(["/scene", "/summary"])
        topics: list[str] = []
        while (got := client.receive(timeout=60)) is not None:
            topics.append(got.topic)
    finally:
        client.close()
    out, err = rep.communicate(timeout=60)
    assert rep.returncode == 0, err
    assert topics.count("/scene") == recorded
    assert topics[-1] == "/summary"
    assert "served" in out


def test_a_taken_port_is_one_line(cache_dir: Path, tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        p = mansoc_run(FIG4, tmp_path / "run", "--foxglove", str(port), cache=cache_dir)
        _, err = p.communicate(timeout=60)
    assert p.returncode == 2
    assert err.strip().count("\n") == 0
    assert "--foxglove" in err
    assert "in use" in err
    assert not (tmp_path / "run").exists()


def test_ctrl_c_while_waiting_for_a_viewer_is_a_clean_stop(cache_dir: Path, tmp_path: Path) -> None:
    port = free_port()
    out = tmp_path / "run"
    run = mansoc_run(FIG4, out, "--foxglove", str(port), cache=cache_dir)
    client = FoxgloveClient(f"ws://127.0.0.1:{port}")  # the server is up: the run is waiting
    client.close()
    time.sleep(0.3)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=30)
    assert run.returncode == 130, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["iterations"] == 0
    assert read_run(out / "run.mcap").complete


def test_the_shipped_layout_shows_what_a_run_serves(cache_dir: Path, tmp_path: Path) -> None:
    from mansoc import experiment

    layout = json.loads((ROOT / "docs/foxglove-layout.json").read_text())
    panels = layout["configById"]
    kinds = {name.split("!")[0] for name in panels}
    assert {"3D", "Plot", "Table"} <= kinds
    three_d = next(v for k, v in panels.items() if k.startswith("3D!"))
    assert three_d["topics"]["/scene"]["visible"] is True
    assert three_d["followTf"] == "object"
    exp = experiment.load(CONFIGS / "fig10_four_fingers.yaml", progress=False)
    r = experiment.run(exp, tmp_path / "run", experiment.RunOptions(hardware="none", figure=False))
    topics = {m.topic for m in read_run(r.mcap).messages}
    used = {p["value"].split(".")[0] for v in panels.values() for p in v.get("paths", [])}
    used |= {v["topicPath"] for v in panels.values() if "topicPath" in v}
    assert "/bb/task_error" in used
    assert "/attention" in used
    assert used <= topics, used - topics
    # Every panel the layout names is placed in the mosaic.

    def leaves(node: object) -> set[str]:
        if isinstance(node, str):
            return {node}
        assert isinstance(node, dict)
        return leaves(node["first"]) | leaves(node["second"])

    assert leaves(layout["layout"]) == set(panels)
