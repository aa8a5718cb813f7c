"""Experiments on mesh objects (docs/meshes.md), end to end: a mesh config scored and run like
any other, its contacts' surface points on the blackboard and in the summary, the mesh drawn in
the scene; a bad mesh config refused with one line and nothing written."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from mansoc import experiment
from mansoc.io.replay import read_run
from tests.conftest import CONFIGS
from tests.test_cli import mansoc

FIG5 = {
    "name": "mesh_case",
    "object": {"shape": "mesh", "file": str(CONFIGS / "objects" / "cylinder.stl"), "friction": 0.5},
    "task": {"robustness": [1, 1, 1, 1, 1, 1]},
    "contacts": [
        {"name": "fixed", "start": {"point": [0.0508, 0.0, 0.0]}, "fixed": True},
        {"name": "moving", "start": {"point": [0.0254, 0.0439941, 0.02]}},
    ],
    "hardware": "none",
}


_HOLD = yaml.safe_load((CONFIGS / "hold.yaml").read_text())


def _write(tmp_path: Path, cfg: dict[str, object], name: str = "case.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_a_mesh_experiment_scores_its_start_as_the_analytic_one(cache_dir: Path) -> None:
    out = mansoc("evaluate", str(CONFIGS / "mesh_cylinder.yaml"), cache=cache_dir)
    assert out.returncode == 0, out.stderr
    mesh = json.loads(out.stdout)
    exact = json.loads(
        mansoc("evaluate", str(CONFIGS / "fig5_two_sites.yaml"), cache=cache_dir).stdout
    )
    assert mesh["rank"] == exact["rank"] == 5
    assert mesh["error"] == pytest.approx(exact["error"], rel=1e-4)
    for c in mesh["contacts"]:
        assert c["face"] is not None
        assert sum(c["bary"]) == pytest.approx(1.0)
        assert (c["u"], c["v"]) == (0.0, 0.0)


def test_a_mesh_experiment_runs_to_the_antipodal_grasp(tmp_path: Path) -> None:
    exp = experiment.load(CONFIGS / "mesh_cylinder.yaml", progress=False)
    r = experiment.run(exp, tmp_path, experiment.RunOptions(figure=True))
    s = r.summary
    assert s["status"] == "converged"
    assert s["error_final"] == pytest.approx(2.0, abs=1e-6)
    moving = next(c for c in s["contacts"] if c["name"] == "moving")
    assert moving["position"] == pytest.approx([-0.0508, 0.0, 0.0], abs=2e-4)  # antipodal
    log = read_run(r.mcap)
    contacts = [m.data["value"]["contacts"] for m in log.topic("/bb/contacts")]
    assert len(contacts) == s["iterations"] + 1  # the start, then the migration step by step
    assert all(c["face"] is not None and c["bary"] is not None for cs in contacts for c in cs)
    with r.mcap.open("rb") as fh:  # the scene as Foxglove decodes it
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        scenes = [d for *_, d in reader.iter_decoded_messages(topics=["/scene"])]
    drawn = [e for sc in scenes for e in sc.entities if e.id == "object"]
    assert drawn
    assert len(drawn[0].triangles[0].indices) == 3 * 1024
    assert len(drawn[0].triangles[0].points) == 514  # the 256-gon's rings and the caps' centres


@pytest.mark.parametrize("fixed", [False, True], ids=["both-free", "one-fixed"])
def test_contacts_on_adjacent_faces_of_the_box_migrate_to_opposite_faces(
    tmp_path: Path, fixed: bool
) -> None:
    """Started on the +x and +y faces' centres, the contacts end on opposite faces — the
    antipodal pair, rank 5, error 2.0 — crossing the box's edges, which the gradient on a face
    cannot see across. With the +x contact fixed, the other goes round to the −x face."""
    cfg = yaml.safe_load((CONFIGS / "mesh_box_pair.yaml").read_text())
    cfg["object"]["file"] = str(CONFIGS / "objects" / "box.stl")
    cfg["contacts"][0]["fixed"] = fixed
    exp = experiment.load(_write(tmp_path, cfg), progress=False)
    out, cs = experiment.condition(exp)
    ev = cs.evaluate(exp.task)
    assert out.status == "converged"
    assert ev.rank == 5
    assert ev.error == pytest.approx(2.0, abs=1e-4)
    n, p = cs.frame.n, cs.frame.p
    assert float(n[0] @ n[1]) == pytest.approx(-1.0, abs=1e-12)  # opposite faces
    axis = int(np.argmax(np.abs(n[0])))
    half = [0.04, 0.03, 0.025][axis]  # each on its face
    assert abs(p[0, axis]) == pytest.approx(half)
    assert abs(p[1, axis]) == pytest.approx(half)
    line = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
    assert abs(float(line @ n[0])) > 0.999  # inside both friction cones, by far
    if fixed:
        np.testing.assert_allclose(p, [[0.04, 0.0, 0.0], [-0.04, 0.0, 0.0]], atol=2e-4)


def test_a_point_start_on_the_analytic_cylinder_is_its_closest_site(tmp_path: Path) -> None:
    cfg = yaml.safe_load((CONFIGS / "fig5_two_sites.yaml").read_text())
    cfg["contacts"][1]["start"] = {"point": [0.04, 0.04, 0.02]}  # off the surface, 45°
    exp = experiment.load(_write(tmp_path, cfg), progress=False)
    assert math.degrees(exp.contacts.u[1]) == pytest.approx(45.0)
    assert exp.contacts.v[1] == pytest.approx(0.02)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda c: c["object"].update(file="nowhere.stl"), "no such file"),
        (lambda c: c["object"].update(file="bad.obj"), "NaN or infinite"),
        (lambda c: c["contacts"][1].update(start={"u_deg": 30}), "starts at a point"),
        (
            lambda c: c.update(
                hand=_HOLD["hand"],
                actuation={**_HOLD["actuation"], "motion": "rotate", "angle_deg": 90},
            ),
            "not turned by finger gaits",
        ),
        (lambda c: c["object"].update(fillet=-0.001), "fillet: Input should be greater"),
        (lambda c: c["object"].update(scale=-1), "scale"),
    ],
)
def test_a_bad_mesh_config_exits_2_and_writes_nothing(
    cache_dir: Path, tmp_path: Path, change: object, message: str
) -> None:
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n")
    cfg = json.loads(json.dumps(FIG5))
    change(cfg)  # type: ignore[operator]
    path = _write(tmp_path, cfg)
    out_dir = tmp_path / "out"
    out = mansoc("run", str(path), "--out", str(out_dir), "-q", cache=cache_dir)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert message in lines[0]
    assert str(path) in lines[0] or "nowhere.stl" in lines[0] or "bad.obj" in lines[0]
    assert not out_dir.exists()


@pytest.mark.parametrize("u_deg", [20.0, 45.0, 135.0])
def test_fig4_on_the_mesh_cylinder_ends_at_the_plus_y_site(tmp_path: Path, u_deg: float) -> None:
    """fig4's plateau on the 256-segment mesh: the tie-break leads the contact to +y as on the
    analytic cylinder, which the faces' sag would not let it do (docs/meshes.md)."""
    cfg = yaml.safe_load((CONFIGS / "fig4_single_contact.yaml").read_text())
    cfg["object"] = FIG5["object"]
    u = math.radians(u_deg)
    cfg["contacts"][0]["start"] = {"point": [0.0508 * math.cos(u), 0.0508 * math.sin(u), 0.0]}
    exp = experiment.load(_write(tmp_path, cfg), progress=False)
    outcome, cs = experiment.condition(exp)
    assert outcome.status == "converged"
    p = cs.frame.p[0]
    assert math.degrees(math.atan2(p[1], p[0])) == pytest.approx(90.0, abs=0.1)
    assert cs.evaluate(exp.task).error == pytest.approx(29 / 3, rel=1e-5)


def test_the_hand_conditions_on_the_mesh_cylinder(tmp_path: Path) -> None:
    """fig10 on the mesh cylinder (configs/mesh_cylinder_hand.yaml): the Object, Hand and Finger
    prerogatives on a mesh, the links' clearance from its signed-distance grid — converged,
    every finger reaching, the error within 1 % of the analytic fig10's."""
    analytic = experiment.load(CONFIGS / "fig10_four_fingers.yaml", progress=False)
    _, exact = experiment.condition(analytic)
    exp = experiment.load(CONFIGS / "mesh_cylinder_hand.yaml", progress=False)
    r = experiment.run(exp, tmp_path, experiment.RunOptions(figure=False))
    s = r.summary
    assert s["status"] == "converged"
    assert s["error_final"] < 0.1 * s["error_initial"]
    assert s["error_final"] == pytest.approx(exact.evaluate(analytic.task).error, rel=1e-2)
    assert [f["reachable"] for f in s["fingers"]] == [True] * 4


WITH_HAND = sorted(
    p.stem for p in CONFIGS.glob("mesh_*.yaml") if "hand" in yaml.safe_load(p.read_text())
)


def test_the_mesh_experiments_with_a_hand_are_found() -> None:
    assert WITH_HAND == ["mesh_cylinder_hand", "mesh_mug_hold"]


@pytest.mark.parametrize("stem", WITH_HAND)
def test_a_hand_on_a_mesh_keeps_its_links_out_of_it(tmp_path: Path, stem: str) -> None:
    """Every finger reaches, and no link is inside the mesh at any logged state — by trimesh's
    exact query, not the signed-distance grid the planner samples."""
    from mansoc.domain.mesh import MeshObject
    from mansoc.domain.reach import links_clearance

    exp = experiment.load(CONFIGS / f"{stem}.yaml", progress=False)
    r = experiment.run(exp, tmp_path, experiment.RunOptions(figure=False))
    assert r.exit_code == 0
    assert [f["reachable"] for f in r.summary["fingers"]] == [True] * 4
    exact = MeshObject(exp.obj.surface.mesh)  # type: ignore[attr-defined]
    states = [m.data["value"] for m in read_run(r.mcap).topic("/bb/fingers")]
    assert len(states) > 5
    for state in states:
        points = np.array([f["points"] for f in state["fingers"]])  # (4, 5, 3)
        assert np.all(links_clearance(points, exact) > 0)


def test_the_mug_is_held_on_the_kinematic_hand_proxy(cache_dir: Path, tmp_path: Path) -> None:
    """The mesh goes over the bus to a real hand proxy process, which guards the fingers'
    moves against it: every finger makes its contact, and the hold completes."""
    out = tmp_path / "run"
    cfg = CONFIGS / "mesh_mug_hold.yaml"
    p = mansoc("run", str(cfg), "--hardware", "embedded", "--out", str(out), "-q", cache=cache_dir)
    assert p.returncode == 0, p.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "completed"
    assert s["hardware"]["execution"]["contacts_made"] == 4
    sent = [m.data for m in read_run(out / "run.mcap").topic("/hw/hand/cmd")]
    (obj,) = [c for c in sent if c.get("op") == "object"]
    assert obj["shape"] == "mesh"
    assert len(obj["mesh"]["faces"]) == 1564  # the mug's, every one


def test_an_open_mesh_runs_with_one_warning_naming_the_consequence(
    cache_dir: Path, tmp_path: Path
) -> None:
    import trimesh

    box = trimesh.creation.box((0.1, 0.06, 0.05))
    box.update_faces(np.arange(len(box.faces)) >= 2)  # one face of the box left open
    box.export(tmp_path / "open.ply")
    cfg = json.loads(json.dumps(FIG5))
    cfg["object"]["file"] = "open.ply"  # relative: from the experiment file
    cfg["contacts"][0]["start"] = {"point": [0.05, 0.0, 0.0]}
    cfg["contacts"][1]["start"] = {"point": [-0.05, 0.0, 0.0]}
    out = mansoc("evaluate", str(_write(tmp_path, cfg)), "-q", cache=cache_dir)
    assert out.returncode == 0, out.stderr
    warnings = out.stderr.strip().splitlines()
    assert len(warnings) == 1
    assert "not closed" in warnings[0]
    assert "guesses" in warnings[0]
    assert json.loads(out.stdout)["rank"] == 5
