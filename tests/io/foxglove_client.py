"""A minimal Foxglove WebSocket client (subprotocol ``foxglove.websocket.v1``), as a viewer
speaks it: read the advertised channels, subscribe by topic, receive binary message frames, and
decode protobuf payloads with the schemas the server advertised."""

from __future__ import annotations

import base64
import contextlib
import json
import struct
import time
from dataclasses import dataclass
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

__all__ = ["FoxgloveClient", "Received"]

SUBPROTOCOL = "foxglove.websocket.v1"
_MESSAGE_DATA = 0x01


@dataclass(frozen=True)
class Received:
    topic: str
    t_ns: int
    data: bytes
    at: float  # time.monotonic() when it arrived


class FoxgloveClient:
    """Connects (retrying until ``timeout``) and keeps what the server advertises."""

    def __init__(
        self, url: str, timeout: float = 60.0, subprotocols: tuple[str, ...] = (SUBPROTOCOL,)
    ) -> None:
        deadline = time.monotonic() + timeout
        self._stack = contextlib.ExitStack()
        while True:
            try:
                offered: Any = list(subprotocols)
                self.ws: ClientConnection = self._stack.enter_context(
                    connect(url, subprotocols=offered)
                )
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        assert self.ws.subprotocol in subprotocols
        self.channels: dict[str, dict[str, Any]] = {}
        self.server_info: dict[str, Any] | None = None
        self._subs: dict[int, str] = {}
        self._classes: dict[str, Any] = {}

    def _control(self, text: str) -> None:
        msg = json.loads(text)
        if msg.get("op") == "serverInfo":
            self.server_info = msg
        elif msg.get("op") == "advertise":
            for ch in msg["channels"]:
                self.channels[ch["topic"]] = ch
        elif msg.get("op") == "unadvertise":
            ids = set(msg["channelIds"])
            self.channels = {t: c for t, c in self.channels.items() if c["id"] not in ids}

    def wait_for(self, topics: list[str], timeout: float = 60.0) -> None:
        """Read control messages until every topic is advertised."""
        deadline = time.monotonic() + timeout
        while not all(t in self.channels for t in topics):
            remaining = deadline - time.monotonic()
            assert remaining > 0, f"not advertised: {set(topics) - set(self.channels)}"
            try:
                frame = self.ws.recv(timeout=remaining)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                self._control(frame)

    def subscribe(self, topics: list[str]) -> None:
        subs = []
        for topic in topics:
            sub_id = len(self._subs) + 1
            self._subs[sub_id] = topic
            subs.append({"id": sub_id, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def receive(self, timeout: float) -> Received | None:
        """The next message frame, None at the timeout or when the server closed."""
        deadline = time.monotonic() + timeout
        while (remaining := deadline - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=remaining)
            except TimeoutError:
                return None
            except ConnectionClosed:
                return None
            if isinstance(frame, str):
                self._control(frame)
                continue
            if frame[0] != _MESSAGE_DATA:
                continue
            sub_id, t_ns = struct.unpack_from("<IQ", frame, 1)
            return Received(self._subs[sub_id], t_ns, bytes(frame[13:]), time.monotonic())
        return None

    def decode(self, topic: str, data: bytes) -> Any:
        """A protobuf message of ``topic``, decoded with the schema the server advertised."""
        cls = self._classes.get(topic)
        if cls is None:
            ch = self.channels[topic]
            assert ch["encoding"] == "protobuf"
            fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(ch["schema"]))
            pool = descriptor_pool.DescriptorPool()
            for fd in fds.file:
                pool.Add(fd)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(ch["schemaName"]))
            self._classes[topic] = cls
        return cls.FromString(data)

    def close(self) -> None:
        self._stack.close()
