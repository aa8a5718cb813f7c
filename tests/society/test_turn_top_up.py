"""A rotation with a hand that senses the object ends when the object has turned, not when the
plan has: the shortfall the hand senses is turned on (ActuationAgent._top_up). The sensed turn
is a stub here (unit level); tests/io/test_rotate_on_proxies.py turns the object on the MuJoCo
hand and measures its turn from the MCAP."""

from __future__ import annotations

from typing import Any

import pytest

from tests.society.societies import actuation_agent

pytestmark = pytest.mark.usefixtures("workspace")


class _SensedTurn:
    def __init__(self, turn: float | None) -> None:
        self.turn = turn
        self.asked: list[float] = []

    def sensed_turn(self, angle_deg: float) -> float | None:
        self.asked.append(angle_deg)
        return self.turn


def _rotation(target: float = 180.0) -> Any:
    act = actuation_agent("rotate")
    act.target = target
    act.angle_deg = target  # the planned turn is done
    return act


def test_a_lagging_object_is_turned_on_by_its_shortfall() -> None:
    act = _rotation()
    act.sensing = _SensedTurn(179.97)
    assert act._done() is True
    assert act._top_up() is True
    # On by what the object lacks, and the margin: 180.1 − 179.97 = 0.13°.
    assert act.angle_deg == pytest.approx(180.0 - 0.13, abs=1e-12)
    assert act._done() is False
    assert act.sensing.asked == [180.0]


def test_an_object_past_the_target_and_its_margin_ends_the_turn() -> None:
    act = _rotation()
    act.sensing = _SensedTurn(180.1 + 1e-6)
    assert act._top_up() is False
    assert act.angle_deg == 180.0
    act.sensing = _SensedTurn(180.05)  # past the target but inside the margin: on
    assert act._top_up() is True


def test_a_turn_the_other_way_tops_up_the_other_way() -> None:
    act = _rotation(-90.0)
    act.sensing = _SensedTurn(-89.95)
    assert act._top_up() is True
    assert act.angle_deg == pytest.approx(-90.0 + 0.15, abs=1e-12)
    act.angle_deg = -90.0
    act.sensing = _SensedTurn(-90.2)
    assert act._top_up() is False


def test_no_top_up_without_a_sensed_object_or_past_the_budget() -> None:
    act = _rotation()
    act.sensing = _SensedTurn(None)  # the kinematic hand senses no object pose
    assert act._top_up() is False
    act.sensing = None  # no hardware
    assert act._top_up() is False
    act.sensing = _SensedTurn(170.0)  # an object that never follows: at most top_ups more
    tops = 0
    while act._top_up():
        tops += 1
        act.angle_deg = 180.0
    assert tops == act.top_ups == 20
