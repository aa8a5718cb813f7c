"""The control loop's clock: absolute ticks, a late step followed at once, a stall restarting the
clock instead of a burst; and a paced hold that takes its ticks' time, end to end."""

from __future__ import annotations

import asyncio
import itertools
import os
import threading
from pathlib import Path
from typing import Any

import pytest
import yaml

from mansoc import experiment
from mansoc.io.replay import read_run
from mansoc.society.clock import RESTART_PERIODS, ControlClock
from tests.conftest import CONFIGS


class _Time:
    """A clock that moves only when the loop sleeps or a step "works"."""

    def __init__(self) -> None:
        self.now = 10.0
        self.cpu = 1.0  # the loop thread's CPU time: moves only when a step "works"
        self.slept: list[float] = []

    def work(self, seconds: float, cpu: float | None = None) -> None:
        self.now += seconds
        self.cpu += seconds if cpu is None else cpu

    def clock(self) -> float:
        return self.now

    async def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += seconds


def _clock(rate_hz: float = 1000.0) -> tuple[ControlClock, _Time]:
    t = _Time()
    return ControlClock(rate_hz, clock=t.clock, sleep=t.sleep, cpu=lambda: t.cpu), t


def test_steps_start_on_their_ticks() -> None:
    clock, t = _clock(1000.0)
    starts = []
    for _ in range(5):
        asyncio.run(clock.tick())
        starts.append(t.now)
        t.now += 0.0004  # each step works 0.4 ms
    assert starts == pytest.approx([10.0 + 0.001 * k for k in range(5)], abs=1e-12)
    assert t.slept == pytest.approx([0.0006] * 4, abs=1e-12)
    assert (clock.steps, clock.late, clock.restarts) == (5, 0, 0)


def test_a_late_step_is_followed_at_once_and_the_mean_rate_kept() -> None:
    clock, t = _clock(1000.0)
    asyncio.run(clock.tick())
    t.now += 0.0025  # a slow step: 2.5 periods
    asyncio.run(clock.tick())  # tick 1 (10.001) passed: at once
    assert t.slept == []
    assert clock.late == 1
    assert clock.max_late_s == pytest.approx(0.0015, abs=1e-12)
    asyncio.run(clock.tick())  # tick 2 (10.002) passed too
    asyncio.run(clock.tick())  # tick 3 (10.003) is 0.5 ms away
    assert t.slept == pytest.approx([0.0005], abs=1e-12)
    assert t.now == pytest.approx(10.003, abs=1e-12)
    assert clock.restarts == 0


def test_a_stall_restarts_the_clock_instead_of_a_burst() -> None:
    clock, t = _clock(100.0)
    asyncio.run(clock.tick())
    t.now += (RESTART_PERIODS + 2) * 0.01  # a stall of seven periods
    asyncio.run(clock.tick())
    assert clock.restarts == 1
    stalled = t.now
    asyncio.run(clock.tick())  # one period after the restart, not at once
    assert t.now == pytest.approx(stalled + 0.01, abs=1e-12)


def test_restart_starts_at_once_without_counting_a_late_step() -> None:
    clock, t = _clock(100.0)
    asyncio.run(clock.tick())
    t.now += 3.0  # away for a regrasp
    clock.restart()
    asyncio.run(clock.tick())
    assert t.slept == []
    assert (clock.late, clock.restarts, clock.max_late_s) == (0, 0, 0.0)
    assert clock.summary() == {
        "rate_hz": 100.0,
        "steps": 2,
        "late_steps": 0,
        "restarts": 0,
        "max_late_ms": 0.0,
        "loop_cpu_ms": None,  # the one period there was, the loop was away for
        "realtime_priority": None,
    }


def _policy() -> tuple[int, int]:
    return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority


class _Idle:
    """A thread of the process that waits, and tells its scheduling policy when asked."""

    def __init__(self) -> None:
        self.go = threading.Event()
        self.tid = 0
        started = threading.Event()

        def run() -> None:
            self.tid = threading.get_native_id()
            started.set()
            self.go.wait(10)

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()
        started.wait(10)

    def policy(self) -> tuple[int, int]:
        return os.sched_getscheduler(self.tid), os.sched_getparam(self.tid).sched_priority

    def stop(self) -> None:
        self.go.set()
        self.thread.join(10)


def test_pacing_at_realtime_priority_is_given_back() -> None:
    """While pacing, the thread is under SCHED_FIFO at the priority asked and the process's
    other threads one below — where the machine permits it; where not, the refusal is said —
    and after it, every thread as it was (an exception too), and one started meanwhile at the
    ordinary priority."""
    before = _policy()
    helper = _Idle()
    helper_before = helper.policy()
    clock = ControlClock(1000.0, realtime_priority=7)
    seen: list[tuple[int, int]] = []
    late: list[_Idle] = []

    def step() -> None:
        with clock.paced():
            seen.extend([_policy(), helper.policy()])
            late.append(_Idle())  # started while pacing: inherits the loop's priority
            raise RuntimeError("a step failed")

    try:
        with pytest.raises(RuntimeError, match="a step failed"):
            step()
        assert _policy() == before
        assert helper.policy() == helper_before
        assert late[0].policy() == (os.SCHED_OTHER, 0)
    finally:
        helper.stop()
        for thread in late:
            thread.stop()
    if clock.refused is None:
        assert seen == [(os.SCHED_FIFO, 7), (os.SCHED_FIFO, 6)]
        assert clock.summary()["realtime_priority"] == 7
    else:
        assert seen == [before, helper_before]
        assert clock.summary()["realtime_priority"] is None


def test_a_refused_priority_is_said_once_and_paces_at_the_ordinary_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A machine that does not permit real-time priority (EPERM): the loop paces as it is,
    the refusal is kept (and not asked again), and the summary reports no priority."""
    calls: list[Any] = []

    def refuse(*args: Any) -> None:
        calls.append(args)
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    clock = ControlClock(1000.0, realtime_priority=10)
    said: list[str] = []
    for _ in range(3):
        with clock.paced(said.append):
            pass
    assert len(calls) == 1
    assert said == [f"real-time priority refused: {clock.refused}; paced at the ordinary priority"]
    assert clock.refused is not None
    assert clock.refused.startswith("Operation not permitted (needs Linux and root, CAP_SYS_NICE")
    assert clock.summary()["realtime_priority"] is None


def test_no_priority_asked_changes_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: pytest.fail("asked for a priority"))
    with ControlClock(1000.0).paced():
        pass


def test_the_loop_cpu_is_per_period_and_leaves_out_the_time_away() -> None:
    """0.4 ms of CPU a step, one step preempted (1.5 ms of the wall, 0.4 of CPU), then a
    regrasp away (2 s of CPU, not counted): 0.4 ms a period."""
    clock, t = _clock(1000.0)
    for k in range(6):
        asyncio.run(clock.tick())
        t.work(0.0015 if k == 2 else 0.0004, cpu=0.0004)
    t.work(3.0, cpu=2.0)
    clock.restart()
    for _ in range(3):
        asyncio.run(clock.tick())
        t.work(0.0004)
    assert clock.cpu_periods == 5 + 2
    assert clock.summary()["loop_cpu_ms"] == pytest.approx(0.4, abs=1e-9)


def test_a_rate_must_be_positive() -> None:
    with pytest.raises(ValueError, match="positive"):
        ControlClock(0.0)


@pytest.mark.usefixtures("workspace")
def test_a_hold_paced_at_realtime_priority_gives_it_back(tmp_path: Path) -> None:
    """hold at 200 Hz for 20 steps with ``realtime_priority``: the run completes, its summary
    says the priority it paced at (or, refused, its log says why), and the thread that ran it
    is at its own priority again afterwards."""
    cfg = yaml.safe_load((CONFIGS / "hold.yaml").read_text())
    cfg["actuation"].update(steps=20, rate_hz=200.0, realtime_priority=5)
    path = tmp_path / "hold.yaml"
    path.write_text(yaml.safe_dump(cfg))
    before = _policy()
    exp = experiment.load(path, progress=False)
    r = experiment.run(exp, tmp_path / "run", experiment.RunOptions(hardware="none", figure=False))
    assert _policy() == before
    assert r.summary["status"] == "completed"
    kept = r.summary["actuation"]["clock"]
    said = [m.data["message"] for m in read_run(r.mcap).topic("/log")]
    refusals = [m for m in said if m.startswith("real-time priority refused")]
    if kept["realtime_priority"] is None:
        assert len(refusals) == 1
    else:
        assert kept["realtime_priority"] == 5
        assert refusals == []


@pytest.mark.usefixtures("workspace")
def test_a_paced_hold_takes_its_ticks_time(tmp_path: Path) -> None:
    """hold at 200 Hz for 20 steps, no hardware: its steps are at least a period apart on
    average (a sleep is never shorter than asked); the summary says what the clock kept."""
    cfg = yaml.safe_load((CONFIGS / "hold.yaml").read_text())
    cfg["actuation"].update(steps=20, rate_hz=200.0)
    path = tmp_path / "hold.yaml"
    path.write_text(yaml.safe_dump(cfg))
    exp = experiment.load(path, progress=False)
    r = experiment.run(exp, tmp_path / "run", experiment.RunOptions(hardware="none", figure=False))
    assert r.summary["status"] == "completed"
    kept = r.summary["actuation"]["clock"]
    assert kept["rate_hz"] == 200.0
    assert kept["steps"] == 20
    assert 0.0 < kept["loop_cpu_ms"] < 1e3 / 200.0  # a hold's step is well inside 5 ms
    stamps = [m.log_time_ns for m in read_run(r.mcap).topic("/bb/actuation")]
    assert len(stamps) == 20
    # Step k starts no sooner than its tick, k periods after the first step's: 19 periods
    # from the first entry to the last, less what the first step took before its write (one
    # period allowed for it). Unpaced, the 20 steps take a few milliseconds.
    assert (stamps[-1] - stamps[0]) / 1e9 >= 18 / 200.0
    assert min(b - a for a, b in itertools.pairwise(stamps)) >= 0
