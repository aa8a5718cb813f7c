"""The journal: blackboard entries encoded by pydantic read back as their payloads, batched
without losing their order, and coalesced agent statuses."""

from __future__ import annotations

import asyncio
import math
import time
from pathlib import Path

import pytest
from pydantic import ValidationError

from mansoc.domain.objects import Cylinder
from mansoc.io.journal import (
    AGENT_PERIOD,
    BATCH,
    BATCH_AGE,
    PLANNING_BATCH,
    Journal,
    entry_payload,
)
from mansoc.io.recorder import Recorder
from mansoc.io.replay import read_run
from mansoc.io.scene import SceneBuilder
from mansoc.society.agent import AgentStatus
from mansoc.society.blackboard import Entry
from mansoc.society.state import FingersState, FingerState, HandScoreState


def _entry(key: str, value: object, version: int) -> Entry:
    return Entry(key, value, version, "hand", time.monotonic(), time.time())


def test_journaled_entries_read_back_as_their_payloads(tmp_path: Path) -> None:
    finger = FingerState(
        name="index",
        contact="c_index",
        reachable=True,
        joints=[0.1, -0.2, 1e-17, 0.4],
        index=4.5e-4,
        tip=[0.1, 0.2, 0.3],
        points=[[0.012345678901234567, -2.5e-9, 1e300]] * 5,
    )
    entries = [
        _entry("fingers", FingersState(iteration=3, fingers=[finger, finger]), 1),
        _entry(
            "hand_score",
            HandScoreState(
                iteration=3,
                phase="comply",
                score=-0.6954660000000001,
                translation_step=0.002,
                rotation_step=math.radians(1.0),
                stalled=False,
            ),
            2,
        ),
    ]
    path = tmp_path / "j.mcap"
    with Recorder(path) as rec:
        journal = Journal(rec, SceneBuilder(Cylinder(0.05), 0.5, None))
        for e in entries:
            journal.blackboard(e)
        expected = [entry_payload(e, journal.t0) for e in entries]
    log = read_run(path)
    got = [m.data for m in log.messages if m.topic.startswith("/bb/")]
    assert got == expected  # every float exactly, through pydantic's encoder


def test_a_state_refuses_a_non_finite_number() -> None:
    with pytest.raises(ValidationError):
        HandScoreState(
            iteration=1,
            phase="comply",
            score=float("nan"),
            translation_step=0.002,
            rotation_step=0.01,
            stalled=False,
        )


async def test_agent_statuses_that_only_count_steps_are_coalesced(tmp_path: Path) -> None:
    """200 steps in a burst leave a handful of /agent records, the last with the last count; a
    failure goes out at once, and nothing is left pending after flush()."""

    def status(steps: int, state: str = "idle", error: str | None = None) -> AgentStatus:
        return AgentStatus(
            name="hand",
            state=state,
            has_attention=False,
            steps=steps,
            priority=1,
            resources=("hand_frame",),
            last_error=error,
        )

    path = tmp_path / "a.mcap"
    with Recorder(path) as rec:
        journal = Journal(rec, SceneBuilder(Cylinder(0.05), 0.5, None))
        for k in range(1, 201):
            journal.agent(status(k))
        journal.flush()
        burst = rec.messages
        journal.agent(status(201, "failed", "ZeroDivisionError: boom"))
        await asyncio.sleep(2 * AGENT_PERIOD)  # nothing was pending: nothing more comes
    records = [m.data for m in read_run(path).topic("/agent/hand")]
    assert 2 <= burst <= 5
    assert [r["steps"] for r in records][:burst] == sorted(r["steps"] for r in records[:burst])
    assert records[burst - 1]["steps"] == 200
    assert (records[-1]["state"], records[-1]["steps"]) == ("failed", 201)
    assert len(records) == burst + 1


async def test_a_coalesced_status_goes_out_by_itself_after_the_period(tmp_path: Path) -> None:
    path = tmp_path / "b.mcap"
    with Recorder(path) as rec:
        journal = Journal(rec, SceneBuilder(Cylinder(0.05), 0.5, None))
        for k in (1, 2, 3):
            journal.agent(
                AgentStatus(name="finger", state="idle", has_attention=False, steps=k, priority=0)
            )
        await asyncio.sleep(3 * AGENT_PERIOD)
    assert [m.data["steps"] for m in read_run(path).topic("/agent/finger")] == [1, 3]


def _score(k: int) -> HandScoreState:
    return HandScoreState(
        iteration=k,
        phase="comply",
        score=-1.0 / (k + 1),
        translation_step=0.002,
        rotation_step=0.01,
        stalled=False,
    )


@pytest.mark.parametrize("size", [BATCH, PLANNING_BATCH])
async def test_blackboard_writes_are_batched_in_order(
    tmp_path: Path, size: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With a loop running, writes wait in the batch until a message of another kind, a full
    batch, a flush or the close; the file holds them all, in the order they were made. (The
    batch's age is out of play here: on a loaded machine 256 writes can span it.)"""
    monkeypatch.setattr("mansoc.io.journal.BATCH_AGE", 3600.0)
    path = tmp_path / "batch.mcap"
    n = 5 + size + 2
    with Recorder(path) as rec:
        journal = Journal(rec, SceneBuilder(Cylinder(0.05), 0.5, None))
        journal.batch_size = size
        base = rec.messages
        for k in range(5):
            journal.blackboard(_entry("hand_score", _score(k), k + 1))
        assert rec.messages == base  # held
        journal.log("info", "test", "between")
        assert rec.messages == base + 6  # the batch went out first
        for k in range(5, 5 + size):
            journal.blackboard(_entry("hand_score", _score(k), k + 1))
        assert rec.messages == base + 6 + size  # a full batch goes out by itself
        journal.blackboard(_entry("hand_score", _score(n - 2), n - 1))
        rec.flush()
        assert rec.messages == base + 7 + size  # a flush takes the batch with it
        journal.blackboard(_entry("hand_score", _score(n - 1), n))  # left for the close
    topics = [m.topic for m in read_run(path).messages if m.topic in ("/bb/hand_score", "/log")]
    assert topics == ["/bb/hand_score"] * 5 + ["/log"] + ["/bb/hand_score"] * (size + 2)
    versions = [m.data["version"] for m in read_run(path).topic("/bb/hand_score")]
    assert versions == list(range(1, n + 1))


async def test_a_batch_spanning_its_age_goes_out(tmp_path: Path) -> None:
    path = tmp_path / "age.mcap"
    with Recorder(path) as rec:
        journal = Journal(rec, SceneBuilder(Cylinder(0.05), 0.5, None))
        base = rec.messages
        old = Entry("hand_score", _score(0), 1, "hand", time.monotonic() - 2 * BATCH_AGE, 0.0)
        journal.blackboard(old)
        assert rec.messages == base
        journal.blackboard(_entry("hand_score", _score(1), 2))
        assert rec.messages == base + 2


def test_without_a_loop_a_write_goes_out_at_once(tmp_path: Path) -> None:
    with Recorder(tmp_path / "now.mcap") as rec:
        journal = Journal(rec, SceneBuilder(Cylinder(0.05), 0.5, None))
        base = rec.messages
        journal.blackboard(_entry("hand_score", _score(0), 1))
        assert rec.messages == base + 1
