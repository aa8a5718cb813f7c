"""The society's hand port over the command queue: streamed set-points (a hold's loop runs at its
own rate, the latest set-point wins) and the order of everything asked after them. The queue is a
stub here (unit level): the real one is exercised end to end in test_bus_integration."""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
import pytest

from mansoc.io.execution import QueueHandPort
from mansoc.society.ports import HandRefused


class _SlowQueue:
    """Answers each hand command after ``delay`` s, in order; refuses what ``refuse`` names."""

    def __init__(self, delay: float = 0.02, refuse: str | None = None) -> None:
        self.delay, self.refuse = delay, refuse
        self.sent: list[dict[str, Any]] = []

    async def submit(self, device: str, command: dict[str, Any], timeout: float) -> dict[str, Any]:
        self.sent.append(command)
        await asyncio.sleep(self.delay)
        tag = command.get("tag")
        if self.refuse is not None and tag == self.refuse:
            return {"ok": False, "error": f"refused {tag}"}
        return {"ok": True, "op": command["op"], "fingers": [{"contact": "tip"}]}


def _goals(x: float) -> list[Any]:
    return [("index", np.array([x, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), None)]


def _port(queue: _SlowQueue) -> QueueHandPort:
    return QueueHandPort(queue)  # type: ignore[arg-type]


def _sites(queue: _SlowQueue) -> list[float]:
    return [c["fingers"][0]["site"][0] for c in queue.sent if c["op"] == "grasp"]


async def test_streamed_set_points_return_at_once_and_the_latest_wins() -> None:
    queue = _SlowQueue(delay=0.05)
    port = _port(queue)
    for k in range(10):
        await port.track(_goals(float(k)), wait=False)
        await asyncio.sleep(0)  # a loop's step: the sender gets its turn
    # No round trip waited: ten set-points asked, one on its way, the rest not yet sent.
    assert _sites(queue) == [0.0]
    await port.track(_goals(10.0))  # a waited one goes after the one on its way
    # The first went at once; 1–9 came while it was on its way and only the latest of them
    # would have gone next, but the waited one superseded it.
    assert _sites(queue) == [0.0, 10.0]


async def test_a_streamed_set_point_goes_once_the_one_before_is_answered() -> None:
    queue = _SlowQueue(delay=0.02)
    port = _port(queue)
    await port.track(_goals(1.0), wait=False)
    await asyncio.sleep(0)  # on its way
    await port.track(_goals(2.0), wait=False)
    await port.track(_goals(3.0), wait=False)  # 2 had not gone yet: 3 replaces it
    await port.sent()
    assert _sites(queue) == [1.0, 3.0]


async def test_a_lift_goes_after_the_set_point_on_its_way() -> None:
    queue = _SlowQueue(delay=0.02)
    port = _port(queue)
    await port.track(_goals(1.0), wait=False)
    await asyncio.sleep(0)
    await port.lift("index")
    assert [c["op"] for c in queue.sent] == ["grasp", "open"]


async def test_a_refused_streamed_set_point_is_raised_by_the_next_call() -> None:
    queue = _SlowQueue(delay=0.01, refuse="bad")
    port = _port(queue)
    await port.track(_goals(1.0), wait=False)
    await asyncio.sleep(0)
    queue.sent[0]["tag"] = "bad"  # the proxy refuses this one
    await asyncio.sleep(0.03)
    with pytest.raises(HandRefused, match="refused bad"):
        await port.track(_goals(2.0), wait=False)
    await port.track(_goals(3.0))  # raised once: the port goes on
    assert _sites(queue)[-1] == 3.0
