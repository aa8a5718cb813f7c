"""The arm bounds the hand: at the edge of the PUMA 560's reach the planner keeps every hand
frame one the arm executes (docs/conventions.md, PUMA 560), checked from the run's MCAP on real proxies."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from mansoc import experiment
from mansoc.domain.geometry import Transform
from mansoc.io.replay import read_run
from mansoc.society.blackboard import Entry
from tests.conftest import CONFIGS

pytestmark = pytest.mark.usefixtures("workspace")

EDGE = CONFIGS / "edge_of_reach.yaml"


def test_left_alone_the_hand_drifts_out_of_reach(tmp_path: Path) -> None:
    """The config's point: unbounded, the planner ends at a frame the arm cannot take."""
    cfg = yaml.safe_load(EDGE.read_text())
    bound = experiment.load(EDGE, progress=False).models.arm
    assert bound is not None
    cfg["world"]["arm"] = "none"
    path = tmp_path / "free.yaml"
    path.write_text(yaml.safe_dump(cfg))
    free = experiment.load(path, progress=False)
    assert free.models.arm is None
    frames: list[Transform] = []

    def seen(entry: Entry) -> None:
        if entry.key == "hand_frame":
            v = entry.value
            frames.append(Transform.from_quaternion(v.quaternion_xyzw, v.position))

    experiment.condition(free, on_write=seen)
    assert bound.reaches(frames[0])
    assert not bound.reaches(frames[-1])
    assert bound.margin_of(frames[-1]) < math.radians(-5)


def test_edge_of_reach_executes_inside_the_arms_reach(tmp_path: Path) -> None:
    exp = experiment.load(EDGE, progress=False)
    bound = exp.models.arm
    assert bound is not None
    r = experiment.run(exp, tmp_path / "edge", experiment.RunOptions(hardware="embedded"))
    s = r.summary
    assert (r.exit_code, s["status"]) == (0, "converged")
    assert s["hardware"]["execution"]["ok"]
    assert s["arm"]["reaches"]
    log = read_run(r.mcap)
    frames = log.values("hand_frame")
    assert len(frames) > 10
    margins = [
        bound.margin_of(Transform.from_quaternion(v["quaternion_xyzw"], v["position"]))
        for v in frames
    ]
    assert min(margins) >= bound.margin - 1e-12
    # The bound was active: the planner went to its edge.
    assert min(margins[1:]) < bound.margin + math.radians(0.5)
