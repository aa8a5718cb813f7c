"""The agent base: requests served one at a time, and the status it publishes per step."""

from __future__ import annotations

import asyncio

import pytest

import mansoc.society.agent as agent_module
from mansoc.society.agent import STATUS_PERIOD, Agent, AgentStatus
from mansoc.society.blackboard import Blackboard
from mansoc.society.scheduler import Scheduler


class Doubler(Agent[int, int]):
    name = "doubler"

    async def handle(self, request: int) -> int:
        if request < 0:
            raise ValueError("negative")
        return 2 * request


def _agent() -> tuple[Doubler, list[AgentStatus]]:
    seen: list[AgentStatus] = []
    return Doubler(Blackboard(), Scheduler(), status_sink=seen.append), seen


async def test_steps_that_only_count_go_out_at_most_every_period_and_the_last_at_the_end(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(agent_module, "STATUS_PERIOD", 5.0)  # the steps surely fit in it
    agent, seen = _agent()
    task = asyncio.create_task(agent.serve())
    assert [await agent.ask(k) for k in range(200)] == [2 * k for k in range(200)]
    # 200 steps within the period: only the start went out, the count is pending.
    assert [s.steps for s in seen] == [0]
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert seen[-1].steps == 200  # the last count is not lost with the task
    assert seen[-1].state == "idle"


async def test_a_pending_count_goes_out_by_itself_after_the_period() -> None:
    agent, seen = _agent()
    task = asyncio.create_task(agent.serve())
    for k in range(5):
        await agent.ask(k)
    assert [s.steps for s in seen] == [0]
    await asyncio.sleep(2 * STATUS_PERIOD)
    assert [s.steps for s in seen] == [0, 5]  # the timer sent the latest count
    await asyncio.sleep(2 * STATUS_PERIOD)
    await agent.ask(5)  # a period after the last status: at once
    assert [s.steps for s in seen] == [0, 5, 6]
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert [s.steps for s in seen] == [0, 5, 6]  # nothing pending: nothing more


async def test_a_failure_goes_out_at_once_with_its_error() -> None:
    agent, seen = _agent()
    task = asyncio.create_task(agent.serve())
    await agent.ask(1)
    await agent.ask(2)
    with pytest.raises(ValueError, match="negative"):
        await agent.ask(-1)
    with pytest.raises(ValueError, match="negative"):
        await task
    last = seen[-1]
    assert (last.state, last.steps, last.last_error) == ("failed", 2, "ValueError: negative")


async def test_a_change_of_attention_goes_out_at_once_even_with_a_count_pending(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(agent_module, "STATUS_PERIOD", 5.0)
    agent, seen = _agent()
    task = asyncio.create_task(agent.serve())
    await agent.ask(1)
    await agent.ask(2)  # a count pending on its timer
    agent.scheduler.grant("doubler", "test")
    await agent.ask(3)
    assert [(s.steps, s.has_attention) for s in seen] == [(0, False), (3, True)]
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
