"""The live view: a run (or a replay) served to Foxglove over foxglove-sdk's WebSocket server.

A run's recorder logs every channel — ``/scene`` and ``/tf`` (protobuf), ``/bb/<key>``,
``/agent/<name>``, ``/attention``, ``/log``, ``/summary``, ``/hw/...`` (JSON with JSON Schemas)
— into a foxglove ``Context`` of its own. :class:`LiveView` starts the SDK's WebSocket server as
a second sink on that context, so a viewer on ``ws://HOST:PORT`` (subprotocol
``foxglove.websocket.v1``: Foxglove, Lichtblick) is offered exactly the MCAP file's channels
with their schemas, and gets every message from the moment it subscribes. A viewer that
subscribes mid-run is sent the current scene at once (``on_subscribe``: the journal redraws it),
so it never waits for the next change. The run may wait for a viewer to subscribe to
``/scene`` before it starts (:meth:`LiveView.wait_for_viewer`): a planning run is over in a
fraction of a second.

Two names, one protocol: the SDK's server accepts the WebSocket subprotocol
``foxglove.sdk.v1`` only, the name Foxglove gave its ``foxglove.websocket.v1`` protocol when
the SDK replaced the ws-protocol libraries (the messages are the same). Viewers and clients
written to the protocol's specification, and Lichtblick releases before it learnt the new name,
offer ``foxglove.websocket.v1`` alone. So the SDK's server listens on a loopback port of its
own, and :class:`_SubprotocolRelay` listens on the port the user named: it answers each
connection's opening handshake under the name the client offered and relays the bytes
unchanged (a WebSocket's accept key does not depend on the subprotocol).

The server's callbacks come on its own threads: subscriptions are counted under a lock and
handed to the event loop by whoever sets ``on_subscribe``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import re
import socket
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener

from mansoc.errors import MansocError

if TYPE_CHECKING:
    from mansoc.io.replay import RunLog

__all__ = ["DEFAULT_PORT", "LiveView", "LiveViewError", "serve_replay"]

DEFAULT_PORT = 8765  # Foxglove's own default for a WebSocket connection
SDK_SUBPROTOCOL = "foxglove.sdk.v1"
SUBPROTOCOLS = ("foxglove.websocket.v1", SDK_SUBPROTOCOL)  # the same protocol, two names
_PROTOCOL_HEADER = re.compile(rb"(?im)^sec-websocket-protocol:[ \t]*([^\r\n]*)\r\n")
_MAX_HANDSHAKE = 64 * 1024


class LiveViewError(MansocError):
    """The live view's server could not start (the port taken, the host unknown)."""


class _Subscriptions(ServerListener):
    def __init__(self, view: LiveView) -> None:
        self.view = view

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.view._subscribed(channel.topic, +1)

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        self.view._subscribed(channel.topic, -1)


def _read_head(sock: socket.socket) -> bytes | None:
    """An HTTP message's head, up to and with its blank line (None: closed or too long)."""
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(4096)
        if not chunk or len(data) > _MAX_HANDSHAKE:
            return None
        data += chunk
    return data


def _pump(src: socket.socket, dst: socket.socket) -> None:
    with contextlib.suppress(OSError):
        while chunk := src.recv(65536):
            dst.sendall(chunk)
    for sock in (src, dst):
        with contextlib.suppress(OSError):
            sock.shutdown(socket.SHUT_RDWR)


class _SubprotocolRelay:
    """Listens on ``host:port`` and relays each connection to the SDK's server on
    ``127.0.0.1:upstream``, under the subprotocol name the client offered (module doc)."""

    def __init__(self, host: str, port: int, upstream: int) -> None:
        self.upstream = upstream
        self._listener = socket.create_server((host, port), reuse_port=False)
        self.port = int(self._listener.getsockname()[1])
        self._closed = False
        threading.Thread(target=self._accept, name="live-relay", daemon=True).start()

    def _accept(self) -> None:
        while not self._closed:
            try:
                client, _ = self._listener.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(client,), daemon=True).start()

    def _serve(self, client: socket.socket) -> None:
        with contextlib.closing(client):
            head = _read_head(client)
            if head is None:
                return
            match = _PROTOCOL_HEADER.search(head)
            offered = [p.strip() for p in match.group(1).split(b",")] if match else []
            legacy = SDK_SUBPROTOCOL.encode() not in offered and SUBPROTOCOLS[0].encode() in offered
            if legacy and match is not None:
                head = head[: match.start(1)] + SDK_SUBPROTOCOL.encode() + head[match.end(1) :]
            try:
                upstream = socket.create_connection(("127.0.0.1", self.upstream), timeout=5)
            except OSError:
                return
            with contextlib.closing(upstream):
                upstream.settimeout(None)
                upstream.sendall(head)
                answer = _read_head(upstream)
                if answer is None:
                    return
                if legacy:
                    answer = answer.replace(SDK_SUBPROTOCOL.encode(), SUBPROTOCOLS[0].encode(), 1)
                client.sendall(answer)
                back = threading.Thread(target=_pump, args=(upstream, client), daemon=True)
                back.start()
                _pump(client, upstream)
                back.join(timeout=5)

    def close(self) -> None:
        self._closed = True
        with contextlib.suppress(OSError):
            self._listener.close()


class LiveView:
    """A WebSocket server for Foxglove on a foxglove ``Context`` (see the module doc)."""

    def __init__(
        self,
        context: foxglove.Context,
        port: int = DEFAULT_PORT,
        *,
        host: str = "127.0.0.1",
        name: str = "mansoc",
    ) -> None:
        self.host = host
        self._lock = threading.Lock()
        self._topics: Counter[str] = Counter()
        self.on_subscribe: Callable[[str], None] | None = None
        try:
            self.server = foxglove.start_server(
                name=name,
                host="127.0.0.1",
                port=0,
                context=context,
                server_listener=_Subscriptions(self),
            )
        except Exception as exc:  # the SDK raises its own (Rust) errors: one line, no trace
            raise LiveViewError(f"cannot start the live view's server: {exc}") from None
        try:
            self._relay = _SubprotocolRelay(host, port, int(self.server.port))
        except OSError as exc:
            self.server.stop()
            why = exc.strerror or str(exc)
            raise LiveViewError(f"cannot serve the live view on {host}:{port}: {why}") from None
        self.port = self._relay.port

    @property
    def url(self) -> str:
        return f"ws://{'localhost' if self.host == '127.0.0.1' else self.host}:{self.port}"

    def _subscribed(self, topic: str, change: int) -> None:
        with self._lock:
            self._topics[topic] = max(0, self._topics[topic] + change)
        if change > 0 and self.on_subscribe is not None:
            self.on_subscribe(topic)

    def watching(self, topic: str = "/scene") -> bool:
        """Whether any viewer is subscribed to ``topic``."""
        with self._lock:
            return self._topics[topic] > 0

    async def wait_for_viewer(self, timeout: float, topic: str = "/scene") -> bool:
        """Wait up to ``timeout`` seconds for a viewer on ``topic``; whether one came."""
        deadline = time.monotonic() + timeout
        while not self.watching(topic):
            if time.monotonic() >= deadline:
                return False
            await asyncio.sleep(0.05)
        return True

    def stop(self) -> None:
        self._relay.close()
        with contextlib.suppress(Exception):
            self.server.stop()


def serve_replay(
    log: RunLog,
    port: int = DEFAULT_PORT,
    *,
    speed: float = 1.0,
    wait: float = 30.0,
    host: str = "127.0.0.1",
    on_ready: Callable[[LiveView], None] | None = None,
) -> tuple[int, bool]:
    """Serve a recorded run to a viewer with its original timing (scaled by ``speed``): the
    channels and schemas of the file, every message. Waits up to ``wait`` seconds for a viewer
    of ``/scene`` first; returns how many messages were sent and whether a viewer came."""
    context = foxglove.Context()
    channels: dict[str, foxglove.Channel] = {}
    encodings: dict[str, str] = {}
    for m in log.messages:
        encodings.setdefault(m.topic, m.encoding)
    for topic, (name, encoding, schema) in log.schemas.items():
        if topic not in encodings:
            continue
        channels[topic] = foxglove.Channel(
            topic,
            message_encoding=encodings[topic],
            schema=foxglove.Schema(name=name, encoding=encoding, data=schema),
            context=context,
        )
    view = LiveView(context, port, host=host, name="mansoc replay")
    try:
        if on_ready is not None:
            on_ready(view)
        came = asyncio.run(view.wait_for_viewer(wait))
        msgs = [m for m in log.messages if m.topic in channels]
        if not msgs:
            return 0, came
        t0, start = msgs[0].log_time_ns, time.monotonic()
        for m in msgs:
            delay = (m.log_time_ns - t0) / 1e9 / speed - (time.monotonic() - start)
            if delay > 0:
                time.sleep(delay)
            recorded: Any = m.data
            payload = json.dumps(recorded).encode() if m.encoding == "json" else bytes(recorded)
            channels[m.topic].log(payload, log_time=time.time_ns())
        time.sleep(0.2)  # the server's queue drained to the viewer before it stops
        return len(msgs), came
    finally:
        view.stop()
