"""The eclipse-zenoh bus: sessions, key expressions and a thread-safe bridge to asyncio.

Sessions are peers on loopback by default: they listen on ``tcp/127.0.0.1:<port>`` with
multicast and gossip scouting off, so nothing leaves the machine unless ``--listen`` or
``--connect`` names other endpoints (or a zenoh router). zenoh calls handlers on its own
threads (the one that received the data: :func:`direct`, no Python thread per callback);
:class:`AsyncBus` hands every sample and reply to the event loop with
``loop.call_soon_threadsafe`` and closes what it declared, and the session, explicitly.

Key expressions (docs/bus.md), under a configurable prefix (default ``mansoc``):

    <prefix>/run/<run>/bb/<key>      every blackboard write                 JSON
    <prefix>/run/<run>/agent/<name>  agent status                           JSON
    <prefix>/run/<run>/attention     attention switches                     JSON
    <prefix>/run/<run>/summary       the run summary at the end             JSON
    <prefix>/run/<run>/alive         liveliness token of the runtime
    <prefix>/run/<run>/**            queryable: the latest payload of each key above
    <prefix>/hw/<device>/cmd         queryable: a command in, a reply out   JSON
    <prefix>/hw/<device>/state       sensed state at a fixed rate           JSON
    <prefix>/hw/<device>/alive       liveliness token of the proxy
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import orjson
import zenoh

from mansoc.errors import MansocError

if TYPE_CHECKING:
    from mansoc.io.secure import SecureIdentity

__all__ = [
    "AsyncBus",
    "BusConfig",
    "BusError",
    "Keys",
    "decode",
    "decode_strict",
    "direct",
    "encode",
    "encode_finite",
    "free_port",
    "open_session",
    "request_json",
]

JSON = zenoh.Encoding.APPLICATION_JSON


class BusError(MansocError):
    """A bus failure: no session, no reply, a malformed reply."""


def free_port(host: str = "127.0.0.1") -> int:
    """A currently free TCP port on ``host`` (for an ephemeral loopback endpoint)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class BusConfig:
    """Where a session listens and what it connects to; with ``secure``, as whom (mutual TLS
    and access control, :mod:`mansoc.io.secure`)."""

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    prefix: str = "mansoc"
    mode: str = "peer"
    secure: SecureIdentity | None = None
    # The runtime's session (the hub its proxies connect to): the commands it forwards from
    # each remote session, at most this many a second per device (zenoh's downsampling, on
    # ingress only: its own commands are not limited). None: no limit.
    forward_commands_hz: float | None = None

    @classmethod
    def loopback(cls, prefix: str = "mansoc") -> BusConfig:
        return cls(listen=(f"tcp/127.0.0.1:{free_port()}",), prefix=prefix)

    def zenoh_config(self) -> zenoh.Config:
        c = zenoh.Config()
        c.insert_json5("mode", json.dumps(self.mode))
        c.insert_json5("scouting/multicast/enabled", "false")
        c.insert_json5("scouting/gossip/enabled", "false")
        # Small JSON messages gain nothing from shared memory, and each session that used it
        # left a /dev/shm segment open after closing (a file handle leaked per run).
        c.insert_json5("transport/shared_memory/enabled", "false")
        if self.secure is not None:
            from mansoc.io.secure import session_config

            sections = session_config(self.secure, self.prefix)
            for name, value in sections["transport"]["link"].items():
                c.insert_json5(f"transport/link/{name}", json.dumps(value))
            c.insert_json5("access_control", json.dumps(sections["access_control"]))
        if self.forward_commands_hz is not None:
            rule = {
                "id": "forwarded-commands",
                "flows": ["ingress"],
                "messages": ["query"],
                "rules": [
                    {"key_expr": Keys(self.prefix).hw(d, "cmd"), "freq": self.forward_commands_hz}
                    for d in ("arm", "hand")
                ],
            }
            c.insert_json5("downsampling", json.dumps([rule]))
        c.insert_json5("listen/endpoints", json.dumps(self._as_given(self.listen)))
        c.insert_json5("connect/endpoints", json.dumps(self._as_given(self.connect)))
        return c

    def _as_given(self, endpoints: tuple[str, ...]) -> list[str]:
        """``endpoints`` as zenoh is given them: ``tls/`` when secure."""
        if self.secure is None:
            return list(endpoints)
        from mansoc.io.secure import secure_endpoint

        return [secure_endpoint(e) for e in endpoints]

    @property
    def endpoints(self) -> tuple[str, ...]:
        """Where the session listens and connects, as zenoh is given them."""
        return (*self._as_given(self.listen), *self._as_given(self.connect))


def open_session(config: BusConfig) -> zenoh.Session:
    try:
        return zenoh.open(config.zenoh_config())
    except zenoh.ZError as exc:
        raise BusError(
            f"cannot open a zenoh session ({config.listen or config.connect}): {exc}"
        ) from None


@dataclass(frozen=True)
class Keys:
    """The key expressions of one prefix."""

    prefix: str = "mansoc"

    def run(self, run: str, *parts: str) -> str:
        return "/".join((self.prefix, "run", run, *parts))

    def bb(self, run: str, key: str) -> str:
        return self.run(run, "bb", key)

    def agent(self, run: str, name: str) -> str:
        return self.run(run, "agent", name)

    def attention(self, run: str) -> str:
        return self.run(run, "attention")

    def summary(self, run: str) -> str:
        return self.run(run, "summary")

    def run_alive(self, run: str) -> str:
        return self.run(run, "alive")

    def hw(self, device: str, part: str) -> str:
        return f"{self.prefix}/hw/{device}/{part}"


def encode(payload: Any) -> bytes:
    """Strict JSON (a non-finite float is an error, not ``NaN``), compact."""
    return json.dumps(payload, allow_nan=False, separators=(",", ":")).encode()


def encode_finite(payload: Any) -> bytes:
    """:func:`encode` of a payload its maker has checked to be finite, at orjson's speed (a
    500 Hz state stream): orjson writes a non-finite float as ``null`` instead of failing."""
    return orjson.dumps(payload)


def decode_strict(raw: bytes) -> Any:
    """Strict JSON (no ``NaN``/``Infinity``) to Python; ``ValueError`` if it is not."""
    return orjson.loads(raw)


def decode(sample_payload: zenoh.ZBytes) -> Any:
    """A sample's or reply's payload, as :func:`decode_strict`."""
    return decode_strict(sample_payload.to_bytes())


def direct(
    callback: Callable[[Any], None], drop: Callable[[], None] | None = None
) -> zenoh.handlers.Callback[Any]:
    """``callback`` (and ``drop``, when the subscription or query ends) as a zenoh handler run
    on the zenoh thread that received the data.

    zenoh-python's default runs each Python callback on a Python thread of its own, fed by a
    channel: a run had 27 of them, each taking the GIL for every sample it passes on. The
    control loop at real-time priority then waits for the GIL on whichever of them the
    simulation has preempted (measured: docs/performance.md). Every callback here only
    decodes, queues or hands over with ``call_soon_threadsafe``, so it runs where the data
    arrives."""
    return zenoh.handlers.Callback(callback, drop, indirect=False)


def request_json(
    session: zenoh.Session,
    key: str,
    payload: Any,
    timeout: float = 10.0,
    attachment: bytes | None = None,
) -> dict[str, Any]:
    """A blocking query: send ``payload`` to queryable ``key``, return its (first) JSON reply.
    ``attachment``: the query's metadata (a command's run, :mod:`mansoc.io.proxies.lease`).
    Every failure is a :class:`BusError` naming the key: an error reply, a reply that is not a
    JSON object, none at all."""
    start = time.monotonic()
    replies = _ask(session, key, payload, timeout, attachment)
    for reply in replies:
        outcome = _outcome(key, reply)
        if isinstance(outcome, BusError):
            raise outcome
        if outcome is not None:
            return outcome
    raise _unanswered(key, time.monotonic() - start, timeout)


def _ask(
    session: zenoh.Session,
    key: str,
    payload: Any,
    timeout: float,
    attachment: bytes | None,
    handler: zenoh.handlers.Callback[Any] | None = None,
) -> Any:
    """The command query itself (its replies to ``handler``, else a channel returned); a
    query zenoh cannot send is a :class:`BusError`."""
    try:
        return session.get(
            key,
            handler,
            payload=encode(payload),
            encoding=JSON,
            timeout=timeout,
            attachment=attachment,
        )
    except zenoh.ZError as exc:
        raise BusError(f"{key}: not sent ({exc})") from None


def _outcome(key: str, reply: zenoh.Reply) -> dict[str, Any] | BusError | None:
    """A reply as its JSON object or as the error it is (None: neither an answer nor an
    error)."""
    if reply.ok is not None:
        try:
            data = decode(reply.ok.payload)
        except ValueError:
            return BusError(f"{key}: reply is not JSON")
        if not isinstance(data, dict):
            return BusError(f"{key}: reply is not a JSON object")
        return data
    if reply.err is not None:
        return BusError(f"{key}: {reply.err.payload.to_string()}")
    return None


def _unanswered(key: str, elapsed: float, timeout: float) -> BusError:
    """The error of a query that ended after ``elapsed`` s without an answer."""
    if elapsed < 0.9 * timeout:  # the query ended early: no queryable left to answer it
        return BusError(f"{key}: no reply (the query ended after {elapsed:.2f} s unanswered)")
    return BusError(f"{key}: no reply within {timeout} s")


Callback = Callable[[str, Any], None]
RawCallback = Callable[[str, Any, bytes], None]


@dataclass
class AsyncBus:
    """A zenoh session used from asyncio: subscriptions, liveliness and queries (a run
    publishes through :class:`~mansoc.io.bridge.RunPublisher`)."""

    session: zenoh.Session
    keys: Keys
    loop: asyncio.AbstractEventLoop
    _declared: list[Any] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    closed: bool = False

    @classmethod
    def open(cls, config: BusConfig, loop: asyncio.AbstractEventLoop | None = None) -> AsyncBus:
        return cls(open_session(config), Keys(config.prefix), loop or asyncio.get_running_loop())

    def subscribe(self, key_expr: str, callback: Callback) -> None:
        """``callback(key, payload)`` on the event loop for every JSON sample on ``key_expr``."""
        self.subscribe_raw(key_expr, lambda key, data, _raw: callback(key, data))

    def subscribe_raw(self, key_expr: str, callback: RawCallback) -> None:
        """:meth:`subscribe`, the sample's JSON bytes passed too (``callback(key, payload,
        raw)``): whoever records the sample need not encode it again. Decoding happens on
        zenoh's thread, off the event loop."""
        loop = self.loop

        def handler(sample: zenoh.Sample) -> None:
            raw = sample.payload.to_bytes()
            try:  # strict JSON (no NaN), so the bytes can be recorded as they are
                data = decode_strict(raw)
            except ValueError:
                return
            with contextlib.suppress(RuntimeError):  # the loop closed under us
                loop.call_soon_threadsafe(callback, str(sample.key_expr), data, raw)

        self._declared.append(self.session.declare_subscriber(key_expr, direct(handler)))

    def watch_liveliness(self, key_expr: str, callback: Callable[[str, bool], None]) -> None:
        """``callback(key, alive)`` on the loop when a token appears (with history) or vanishes."""
        loop = self.loop

        def handler(sample: zenoh.Sample) -> None:
            alive = sample.kind == zenoh.SampleKind.PUT
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(callback, str(sample.key_expr), alive)

        self._declared.append(
            self.session.liveliness().declare_subscriber(key_expr, direct(handler), history=True)
        )

    def query(self, key_expr: str, callback: Callback, timeout: float = 2.0) -> None:
        """Ask every queryable on ``key_expr``; ``callback(key, payload)`` on the loop for each
        JSON reply (without waiting: the replies come as they come)."""
        loop = self.loop

        def handler(reply: zenoh.Reply) -> None:
            sample = reply.ok
            if sample is None:
                return
            try:
                data = decode(sample.payload)
            except (ValueError, UnicodeDecodeError):
                return
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(callback, str(sample.key_expr), data)

        self.session.get(
            key_expr,
            direct(handler),
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=timeout,
        )

    async def request(
        self, key: str, payload: Any, timeout: float = 10.0, attachment: bytes | None = None
    ) -> dict[str, Any]:
        """:func:`request_json` without a thread blocked on it: the reply, or the query's end
        unanswered, settles a future on the loop (the same errors)."""
        loop = asyncio.get_running_loop()
        answer: asyncio.Future[dict[str, Any]] = loop.create_future()
        start = time.monotonic()

        def settle(outcome: dict[str, Any] | BusError) -> None:  # on the loop
            if answer.done():
                return
            if isinstance(outcome, BusError):
                answer.set_exception(outcome)
            else:
                answer.set_result(outcome)

        def hand_over(outcome: dict[str, Any] | BusError) -> None:
            with contextlib.suppress(RuntimeError):  # the loop closed under us
                loop.call_soon_threadsafe(settle, outcome)

        def on_reply(reply: zenoh.Reply) -> None:
            outcome = _outcome(key, reply)
            if outcome is not None:
                hand_over(outcome)

        def on_end() -> None:  # after the last reply, in order: a reply settles first
            hand_over(_unanswered(key, time.monotonic() - start, timeout))

        _ask(self.session, key, payload, timeout, attachment, direct(on_reply, on_end))
        return await answer

    def close(self) -> None:
        with self._lock:
            if self.closed:
                return
            self.closed = True
        for entity in reversed(self._declared):
            with contextlib.suppress(Exception):
                entity.undeclare()
        self._declared.clear()
        self.session.close()
