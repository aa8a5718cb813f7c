"""The held subset tried on the hand before a finger is lifted (the regrasp agent's LiftTrial):
the finger takes the first leg of its path off the object while the object is watched, and is
put back if the object moves. The hand and what it senses are stubs here (unit level); the MuJoCo runs of
rotate.yaml exercise the real thing."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from mansoc import experiment
from mansoc.domain.geometry import Transform
from mansoc.experiment.wiring import build_society
from mansoc.society.agents.context import finger_state
from mansoc.society.agents.regrasp import LiftTrial, RegraspImpossible, TrialFailed
from mansoc.society.ports import HandRefused
from mansoc.society.scheduler import Scheduler
from mansoc.society.state import FingersState
from tests.conftest import CONFIGS

pytestmark = pytest.mark.usefixtures("workspace")


class _Port:
    def __init__(self) -> None:
        self.calls: list[tuple[str, Any]] = []

    async def track(self, goals: list[Any], wait: bool = True) -> None:
        self.calls.append(("track", goals))

    async def lift(self, finger: str, postures: Any = ()) -> None:
        await asyncio.sleep(0.02)  # the retreat takes the hand some time
        self.calls.append(("lift", (finger, postures)))

    async def place(self, finger: str, site: Any, distal: Any, approach: Any, standoff: Any = None
                    ) -> dict[str, Any]:  # fmt: skip
        self.calls.append(("place", (finger, site, approach)))
        return {"contact": "tip"}


class _Sensing:
    """The object where ``path`` says, one position per read."""

    def __init__(self, path: Iterator[np.ndarray]) -> None:
        self.path = path
        self.rebased = 0

    def object_position(self) -> np.ndarray:
        return next(self.path)

    def rebase(self, angle_deg: float) -> bool:
        self.rebased += 1
        return True


def _agent(moving_mm_per_read: float) -> tuple[Any, _Port, _Sensing, list[str], FingersState]:
    exp = experiment.load(CONFIGS / "rotate.yaml", progress=False)
    society = build_society(exp, Scheduler())
    for _, coroutine in society.helpers:  # the agents are not run here: only the trial is
        coroutine.close()
    regrasp = society.regrasp
    assert regrasp is not None
    assert exp.hand is not None
    port = _Port()

    def path() -> Iterator[np.ndarray]:
        k = 0
        while True:
            yield np.array([1e-3 * moving_mm_per_read * k, 0.0, 0.0])
            k += 1

    sensing = _Sensing(path())
    told: list[str] = []
    regrasp.port, regrasp.sensing, regrasp.log = port, sensing, told.append
    regrasp.trial = LiftTrial(settle=0.01, hover=0.003, watch=0.05, max_slip=0.002, poll=0.005)
    hand = exp.hand
    fingers = FingersState(
        iteration=0,
        fingers=[
            finger_state(
                hand,
                f.name,
                f"c_{f.name}",
                (f.model.joint_min + f.model.joint_max) / 2,
                1.0,
                Transform.identity(),
            )
            for f in hand.model.fingers
        ],
    )
    return regrasp, port, sensing, told, fingers


GRIPS = {"c_index": [0.0, 1.0, 0.0], "c_middle": [0.0, 1.0, 0.0], "c_ring": [0.0, 1.0, 0.0]}
NORMAL = np.array([0.0, -1.0, 0.0])  # into the object at the thumb's contact (object frame)
RETREAT = (np.zeros(4),)
HELD = ("c_index", "c_middle", "c_ring")


def _reaches(regrasp: Any, monkeypatch: pytest.MonkeyPatch, hover: bool) -> None:
    """Whether the finger can reach the point 3 mm off its contact (the hand model's answer,
    stubbed: the postures here are arbitrary)."""
    reach = SimpleNamespace(reachable=hover)
    monkeypatch.setattr(type(regrasp.models.hand), "reach", lambda *a, **k: reach)


async def _try(regrasp: Any, fingers: FingersState) -> bool:
    return bool(
        await regrasp._try_held(
            "thumb", fingers, Transform.identity(), GRIPS, NORMAL, HELD, 0.0, RETREAT
        )
    )


async def test_a_subset_that_holds_lets_the_finger_go_after_hovering(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    regrasp, port, sensing, told, fingers = _agent(moving_mm_per_read=0.0)
    _reaches(regrasp, monkeypatch, hover=True)
    assert not await _try(regrasp, fingers)  # the lift takes its whole path from the hover
    assert [kind for kind, _ in port.calls] == ["track"]
    hover = {name: site for name, site, _, _ in port.calls[0][1]}
    planned = {f.name: np.array(f.tip) for f in fingers.fingers}
    np.testing.assert_allclose(hover["thumb"] - planned["thumb"], [0.0, 0.003, 0.0], atol=1e-12)
    for name in ("index", "middle", "ring"):
        np.testing.assert_allclose(hover[name], planned[name], atol=1e-12)
    grips = {name: force for name, _, _, force in port.calls[0][1]}
    assert grips["thumb"] is None
    assert all(grips[n] is not None for n in ("index", "middle", "ring"))
    assert told == []
    assert sensing.rebased == 0


async def test_where_it_cannot_hover_the_finger_takes_its_retreat(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    regrasp, port, _, told, fingers = _agent(moving_mm_per_read=0.0)
    _reaches(regrasp, monkeypatch, hover=False)
    assert await _try(regrasp, fingers)  # the rest of its path is to follow
    assert port.calls == [("lift", ("thumb", RETREAT))]
    assert told == []


@pytest.mark.parametrize("hover", [True, False])
async def test_a_subset_that_lets_the_object_move_has_the_finger_put_back(
    monkeypatch: pytest.MonkeyPatch, hover: bool
) -> None:
    regrasp, port, sensing, told, fingers = _agent(moving_mm_per_read=0.5)
    _reaches(regrasp, monkeypatch, hover=hover)
    with pytest.raises(TrialFailed, match=r"did not hold the object when thumb let go"):
        await _try(regrasp, fingers)
    # Off (hovering or retreating), then straight back, as far in again as the object went,
    # with the whole grasp's grip.
    assert [kind for kind, _ in port.calls] == ["track" if hover else "lift", "track"]
    back = {name: (site, force) for name, site, _, force in port.calls[1][1]}
    planned = np.array(fingers.fingers[3].tip)
    deeper = back["thumb"][0] - planned
    assert deeper[1] < -0.002  # along the inward normal (−y here), more than the 2 mm moved
    np.testing.assert_allclose(deeper[[0, 2]], 0.0, atol=1e-12)
    assert all(back[n][1] is not None for n in ("index", "middle", "ring"))
    assert sensing.rebased == 1  # the plan goes on from what was sensed
    assert len(told) == 1
    assert told[0].startswith("sensed: c_index, c_middle, c_ring")


async def test_no_trial_without_a_sensed_object() -> None:
    regrasp, port, _, _, fingers = _agent(moving_mm_per_read=0.0)
    regrasp.sensing.object_position = lambda: None
    assert not await _try(regrasp, fingers)
    assert port.calls == []


async def test_an_object_that_runs_off_as_the_finger_lets_go_is_caught_before_it_backs_off(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The settle is watched: an object 4.5 mm off where it rested before the finger let go
    (more than twice the trial's 2 mm: more than the load shifting to the subset moves it)
    fails the trial at once — the finger never backs off, it presses back in."""
    regrasp, port, sensing, told, fingers = _agent(moving_mm_per_read=4.5)
    regrasp.trial = LiftTrial(settle=0.05, hover=0.003, watch=0.05, max_slip=0.002, poll=0.005)
    _reaches(regrasp, monkeypatch, hover=True)
    with pytest.raises(TrialFailed, match=r"it moved 4\.5 mm"):
        await regrasp._try_held(
            "thumb",
            fingers,
            Transform.identity(),
            GRIPS,
            NORMAL,
            HELD,
            0.0,
            RETREAT,
            np.zeros(3),  # where it rested before the finger let go
        )
    assert [kind for kind, _ in port.calls] == ["track"]  # straight back in, no hover first
    back = {name: site for name, site, _, _ in port.calls[0][1]}
    deeper = back["thumb"] - np.array(fingers.fingers[3].tip)
    np.testing.assert_allclose(deeper, [0.0, -0.004, 0.0], atol=1e-12)  # at most 2 x 2 mm
    assert sensing.rebased == 1
    assert len(told) == 1


async def test_a_command_the_hand_refuses_stops_the_regrasp_safely() -> None:
    """The hand refuses what the regrasp asks (nothing of it is carried out): the run stops
    as a regrasp impossible — an abort with the reason, nothing more sent — not as a crash."""
    regrasp, port, _, _, _ = _agent(moving_mm_per_read=0.0)

    async def refused() -> str:
        port.calls.append(("track", []))
        raise HandRefused("hand refused grasp: fingers[3].site is outside finger thumb's workspace")

    regrasp.replace_one = refused
    regrasp.scheduler.grant("conditioning", "a finger left the envelope")
    regrasp.arm()
    with pytest.raises(RegraspImpossible, match=r"outside finger thumb's workspace: stopped"):
        await asyncio.wait_for(regrasp.run(), timeout=5.0)
    assert port.calls == [("track", [])]  # nothing more went to the hand
