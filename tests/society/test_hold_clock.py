"""A hold's duration is the hand's own time where the hand tells it: a simulated hand that runs
behind the wall's clock is held for its own seconds, not the wall's. The hand's clock is a stub
here (unit level); tests/io/test_sim_proxy.py holds on the MuJoCo hand for 10 s of its time."""

from __future__ import annotations

from typing import Any

import pytest

from tests.society.societies import actuation_agent

pytestmark = pytest.mark.usefixtures("workspace")


class _HandClock:
    def __init__(self) -> None:
        self.t: float | None = None

    def hand_time(self) -> float | None:
        return self.t


def _hold(seconds: float) -> Any:
    act = actuation_agent("hold")
    act.hold_s = seconds
    return act


def test_a_hold_lasts_its_duration_in_the_hands_time() -> None:
    act = _hold(2.0)
    clock = _HandClock()
    act.sensing = clock
    act.steps = 1
    clock.t = 100.0
    assert act._done() is False  # the first step: the hold starts at the hand's 100 s
    clock.t = 101.9
    assert act._done() is False
    clock.t = 102.0
    assert act._done() is True  # 2 s of the hand's time, however long the wall took


def test_without_a_hand_clock_the_wall_counts() -> None:
    act = _hold(3600.0)
    act.sensing = _HandClock()  # a hand that tells no time
    act.steps = 1
    assert act._done() is False
    assert act._done() is False  # an hour of the wall's time has not gone by
    assert act._held_since[0] == "wall"
