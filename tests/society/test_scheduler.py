from __future__ import annotations

import asyncio
import time

import pytest

from mansoc.society.scheduler import AttentionSwitch, Preempted, Scheduler, supervise


async def test_grant_records_switch_when_the_agent_starts() -> None:
    seen: list[AttentionSwitch] = []
    s = Scheduler(on_switch=seen.append)

    async def agent() -> str:
        await s.attention("a")
        return "ran"

    task = asyncio.create_task(agent())
    await asyncio.sleep(0.01)
    assert not task.done()
    s.grant("a", "because")
    assert await asyncio.wait_for(task, 1) == "ran"
    assert len(seen) == 1
    sw = seen[0]
    assert (sw.from_agent, sw.to_agent, sw.cause) == (None, "a", "because")
    assert 0 <= sw.latency_s < 1
    s.grant(None, "done")
    assert s.switches[-1].to_agent is None
    assert s.switches[-1].to_json()["from"] == "a"


async def test_settle_records_a_switch_whose_holder_never_started() -> None:
    """An interrupt at the very end of a run is still in the record, exactly once."""
    s = Scheduler()
    s.grant("actuation", "start")
    await s.attention("actuation")
    s.interrupt("hand proxy lost", to="halt")
    assert [sw.to_agent for sw in s.switches] == ["actuation"]
    await asyncio.sleep(0.01)
    s.settle()
    s.settle()
    last = s.switches[-1]
    assert len(s.switches) == 2
    assert (last.from_agent, last.to_agent, last.cause) == ("actuation", "halt", "hand proxy lost")
    assert last.latency_s >= 0.01


async def test_interrupt_preempts_at_the_next_checkpoint() -> None:
    """A 2 s chunked job is cut off at its next checkpoint and the halt agent starts at once."""
    s = Scheduler()
    steps_after: list[int] = []
    interrupted_at: list[float] = []

    async def worker() -> None:
        await s.attention("actuation")
        for _ in range(400):
            time.sleep(0.005)  # a chunk of numeric work between awaits
            if interrupted_at:
                steps_after.append(1)
            await s.checkpoint("actuation")

    async def halt() -> float:
        await s.attention("halt")
        return time.perf_counter()

    s.grant("actuation", "start")
    w = asyncio.create_task(worker())
    h = asyncio.create_task(halt())
    await asyncio.sleep(0.05)
    interrupted_at.append(time.perf_counter())
    s.interrupt("envelope violated", to="halt")
    started = await asyncio.wait_for(h, 1)
    with pytest.raises(Preempted):
        await w
    assert started - interrupted_at[0] < 0.5  # far less than the 2 s the job would take
    assert sum(steps_after) <= 1  # at most the chunk that was running when the interrupt came
    last = s.switches[-1]
    assert (last.from_agent, last.to_agent, last.cause) == (
        "actuation",
        "halt",
        "envelope violated",
    )
    assert last.latency_s < 0.5


async def test_supervisor_turns_an_exception_into_failed_and_cancels_the_rest() -> None:
    cancelled: list[str] = []

    async def main() -> None:
        try:
            await asyncio.sleep(10)
        finally:
            cancelled.append("main")

    async def helper_ok() -> None:
        try:
            await asyncio.sleep(10)
        finally:
            cancelled.append("helper_ok")

    async def helper_bad() -> None:
        await asyncio.sleep(0.01)
        raise RuntimeError("finger model exploded")

    result = await asyncio.wait_for(
        supervise(("main", main()), [("ok", helper_ok()), ("bad", helper_bad())]), 2
    )
    assert result.status == "failed"
    assert result.agent == "bad"
    assert result.error == "RuntimeError: finger model exploded"
    assert result.traceback is not None
    assert "helper_bad" in result.traceback
    assert sorted(cancelled) == ["helper_ok", "main"]


async def test_supervisor_ends_helpers_when_main_returns() -> None:
    stopped: list[bool] = []

    async def helper() -> None:
        try:
            while True:
                await asyncio.sleep(0.01)
        finally:
            stopped.append(True)

    async def main() -> int:
        await asyncio.sleep(0.02)
        return 1

    result = await asyncio.wait_for(supervise(("main", main()), [("h", helper())]), 2)
    assert result.status == "ok"
    assert stopped == [True]
    assert all(t.done() for t in asyncio.all_tasks() if t is not asyncio.current_task())
