"""The command queue over real zenoh sessions: a device lost mid-command aborts, not refuses."""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import pytest
import zenoh

from mansoc.domain.objects import Cylinder
from mansoc.io.bus import AsyncBus, BusConfig, BusError, encode, free_port, open_session
from mansoc.io.hardware import CommandQueue, HardwareAborted
from mansoc.io.journal import Journal
from mansoc.io.recorder import Recorder
from mansoc.io.replay import read_run
from mansoc.io.scene import SceneBuilder


@pytest.fixture
async def bus_and_device(tmp_path: Path) -> AsyncIterator[tuple[AsyncBus, zenoh.Session, Path]]:
    """The runtime's bus listening on loopback and a device session connected to it."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    bus = AsyncBus.open(BusConfig(listen=(ep,)))
    device = open_session(BusConfig(connect=(ep,)))
    try:
        yield bus, device, tmp_path / "q.mcap"
    finally:
        device.close()
        bus.close()


def _queue(bus: AsyncBus, rec: Recorder) -> CommandQueue:
    return CommandQueue(
        bus, Journal(rec, SceneBuilder(Cylinder(0.05), 0.5, None)), loss_grace_s=0.5
    )


def _answering(device: zenoh.Session, key: str, answer: bool) -> Any:
    """A queryable that replies ``{"ok": true}``, or drops every query unanswered (a dying proxy)."""

    def on_query(query: zenoh.Query) -> None:
        if answer:
            query.reply(key, encode({"ok": True}))

    return device.declare_queryable(key, on_query)


async def _until_routed(queue: CommandQueue, key: str) -> None:
    for _ in range(100):  # the two sessions need a moment to exchange their declarations
        try:
            reply = await queue.bus.request(key, {"op": "status"}, timeout=0.2)
        except BusError:
            await asyncio.sleep(0.05)
            continue
        if reply.get("ok"):
            return
    raise AssertionError("the device never answered")


async def test_a_command_answered_is_journaled_with_its_reply(
    bus_and_device: tuple[AsyncBus, zenoh.Session, Path],
) -> None:
    bus, device, path = bus_and_device
    key = bus.keys.hw("hand", "cmd")
    qbl = _answering(device, key, answer=True)
    with Recorder(path) as rec:
        queue = _queue(bus, rec)
        await _until_routed(queue, key)
        assert await queue.submit("hand", {"op": "status"}) == {"ok": True}
    qbl.undeclare()
    topics = [m.topic for m in read_run(path).messages]
    assert topics == ["/hw/hand/cmd", "/hw/hand/reply"]


@asynccontextmanager
async def _dying_device(
    bus: AsyncBus, device: zenoh.Session, path: Path
) -> AsyncIterator[CommandQueue]:
    """A queue whose device answered once and now drops every query (a proxy dying)."""
    key = bus.keys.hw("hand", "cmd")
    qbl = _answering(device, key, answer=True)
    with Recorder(path) as rec:
        queue = _queue(bus, rec)
        await _until_routed(queue, key)
        qbl.undeclare()
        qbl = _answering(device, key, answer=False)
        try:
            yield queue
        finally:
            qbl.undeclare()


async def test_an_unanswered_command_of_a_device_then_lost_is_an_abort(
    bus_and_device: tuple[AsyncBus, zenoh.Session, Path],
) -> None:
    """The query ends unanswered, the loss is reported 50 ms later: HardwareAborted, not a refusal."""
    async with _dying_device(*bus_and_device) as queue:
        asyncio.get_running_loop().call_later(0.05, queue.halt, "hand proxy lost (test)")
        with pytest.raises(
            HardwareAborted, match=r"hand command abandoned: hand proxy lost \(test\)"
        ):
            await queue.submit("hand", {"op": "grasp"}, timeout=5.0)
        with pytest.raises(HardwareAborted, match="not sent to hand"):
            await queue.submit("hand", {"op": "grasp"})


async def test_an_unanswered_command_of_a_live_device_is_an_error_reply(
    bus_and_device: tuple[AsyncBus, zenoh.Session, Path],
) -> None:
    """No loss follows: after the grace the command fails as a reply saying the query went unanswered."""
    loop = asyncio.get_running_loop()
    async with _dying_device(*bus_and_device) as queue:
        t0 = loop.time()
        reply = await queue.submit("hand", {"op": "grasp"}, timeout=5.0)
        waited = loop.time() - t0
    assert reply["ok"] is False
    assert "unanswered" in reply["error"]
    assert "within" not in reply["error"]
    assert 0.5 <= waited < 4.0  # the grace, not the 5 s timeout
    assert [m.topic for m in read_run(bus_and_device[2]).messages][-1] == "/hw/hand/reply"


async def test_a_request_settles_on_its_reply_and_reports_bad_ones(
    bus_and_device: tuple[AsyncBus, zenoh.Session, Path],
) -> None:
    """The asynchronous query: the reply's object; an error reply, a reply that is not
    JSON and one that is not an object are BusErrors naming the key; and the loop never
    blocks meanwhile (a ticker keeps running through a slow answer)."""
    bus, device, _ = bus_and_device
    answers = {
        "ok": encode({"ok": True, "n": 1}),
        "array": encode([1, 2]),
        "garbage": b"{not json",
    }

    def on_query(query: zenoh.Query) -> None:
        what = str(query.key_expr).rsplit("/", 1)[-1]
        if what == "slow":

            def later() -> None:
                query.reply(query.key_expr, encode({"ok": 1}))
                query.drop()

            threading.Timer(0.3, later).start()
            return
        if what == "err":
            query.reply_err(encode({"error": "refused here"}))
        else:
            query.reply(query.key_expr, answers[what])

    qbl = device.declare_queryable("mansoc/test/*", on_query)
    try:
        for _ in range(100):  # the sessions need a moment to exchange their declarations
            with contextlib.suppress(BusError):
                assert await bus.request("mansoc/test/ok", {}, timeout=0.2) == {"ok": True, "n": 1}
                break
            await asyncio.sleep(0.05)
        else:
            raise AssertionError("the device never answered")
        with pytest.raises(BusError, match=r"^mansoc/test/err: .*refused here"):
            await bus.request("mansoc/test/err", {}, timeout=2.0)
        with pytest.raises(BusError, match=r"^mansoc/test/array: reply is not a JSON object$"):
            await bus.request("mansoc/test/array", {}, timeout=2.0)
        with pytest.raises(BusError, match=r"^mansoc/test/garbage: reply is not JSON$"):
            await bus.request("mansoc/test/garbage", {}, timeout=2.0)
        ticks = 0

        async def ticker() -> None:
            nonlocal ticks
            while True:
                await asyncio.sleep(0.01)
                ticks += 1

        task = asyncio.create_task(ticker())
        assert await bus.request("mansoc/test/slow", {}, timeout=2.0) == {"ok": 1}
        task.cancel()
        assert ticks >= 10  # 0.3 s of a 10 ms ticker: the loop ran while the query waited
    finally:
        qbl.undeclare()


async def test_a_query_nobody_answers_ends_at_once_unanswered(
    bus_and_device: tuple[AsyncBus, zenoh.Session, Path],
) -> None:
    bus, _, _ = bus_and_device
    t0 = time.monotonic()
    with pytest.raises(BusError, match=r"^mansoc/nobody: no reply \(the query ended after"):
        await bus.request("mansoc/nobody", {}, timeout=5.0)
    assert time.monotonic() - t0 < 2.5


async def test_subscriptions_start_no_python_thread_of_their_own(
    bus_and_device: tuple[AsyncBus, zenoh.Session, Path],
) -> None:
    """The callbacks run on zenoh's threads (bus.direct): declaring subscriptions, watching
    liveliness, receiving samples and awaiting replies add no Python thread."""
    bus, device, _ = bus_and_device
    got: list[tuple[str, Any]] = []
    arrived = asyncio.Event()

    def on_sample(key: str, payload: Any) -> None:
        got.append((key, payload))
        arrived.set()

    def on_query(query: zenoh.Query) -> None:
        query.reply(query.key_expr, encode({"ok": True}))

    qbl = device.declare_queryable("mansoc/direct/cmd", on_query)
    before = threading.active_count()
    try:
        for k in range(5):
            bus.subscribe(f"mansoc/direct/{k}", on_sample)
        bus.watch_liveliness("mansoc/direct/alive", lambda key, alive: None)
        for _ in range(100):
            device.put("mansoc/direct/3", encode({"k": 3}))
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(arrived.wait(), 0.05)
                break
        assert got[:1] == [("mansoc/direct/3", {"k": 3})]
        for _ in range(100):  # the queryable's declaration needs a moment to arrive
            with contextlib.suppress(BusError):
                assert await bus.request("mansoc/direct/cmd", {}, timeout=0.5) == {"ok": True}
                break
            await asyncio.sleep(0.02)
        else:
            raise AssertionError("the queryable never answered")
        assert threading.active_count() == before
    finally:
        qbl.undeclare()
