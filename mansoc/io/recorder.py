"""The MCAP recorder: every blackboard write, agent status, attention switch and log line.

JSON channels carry a JSON Schema (``jsonschema`` encoding, ``$ref``s inlined so any viewer can
use it) so Foxglove decodes them; the 3-D scene (``/scene``, ``/tf``) is protobuf, built with the
foxglove-sdk message classes, whose schemas they supply. The experiment YAML goes in as
metadata. Chunks are small and the file is flushed at least every ``flush_interval`` seconds —
on writes, and by :meth:`Recorder.flush_periodically` while the run is quiet — so a killed run
loses at most its last second. ``close`` writes the summary section; a file without it can
still be read record by record.
"""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path
from typing import IO, Any, Protocol

from mcap.writer import CompressionType, Writer

__all__ = ["FoxgloveMessage", "Recorder", "inline_refs"]

JSON_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"


class FoxgloveMessage(Protocol):
    def encode(self) -> bytes: ...


def inline_refs(schema: dict[str, Any]) -> dict[str, Any]:
    """The schema with every ``#/$defs/X`` reference replaced by its definition."""
    defs = schema.get("$defs", {})

    def walk(node: Any) -> Any:
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/$defs/"):
                target = walk(defs[ref.split("/")[-1]])
                extra = {k: walk(v) for k, v in node.items() if k != "$ref"}
                return {**target, **extra}
            return {k: walk(v) for k, v in node.items() if k != "$defs"}
        if isinstance(node, list):
            return [walk(x) for x in node]
        return node

    return walk(schema)  # type: ignore[no-any-return]


class Recorder:
    """Writes one run's MCAP file."""

    def __init__(
        self,
        path: Path,
        *,
        metadata: dict[str, dict[str, str]] | None = None,
        flush_interval: float = 0.5,
        chunk_size: int = 32 * 1024,
    ) -> None:
        self.path = path
        self._file: IO[bytes] = path.open("wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="mansoc")
        for name, data in (metadata or {}).items():
            self._writer.add_metadata(name, data)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence = 0
        self.messages = 0
        self.flush_interval = flush_interval
        self._last_flush = time.monotonic()
        self._closed = False
        self._writer.flush()

    def _schema_id(self, name: str, encoding: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._writer.register_schema(name=name, encoding=encoding, data=data)
            self._schemas[name] = sid
        return sid

    def _channel_id(self, topic: str, encoding: str, schema_id: int) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            cid = self._writer.register_channel(
                topic=topic, message_encoding=encoding, schema_id=schema_id
            )
            self._channels[topic] = cid
        return cid

    def _add(self, channel_id: int, data: bytes, t_ns: int | None) -> None:
        if self._closed:
            return
        now = time.time_ns() if t_ns is None else t_ns
        self._sequence += 1
        self._writer.add_message(
            channel_id=channel_id,
            log_time=now,
            data=data,
            publish_time=now,
            sequence=self._sequence,
        )
        self.messages += 1
        if time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def write_json(
        self,
        topic: str,
        schema_name: str,
        schema: dict[str, Any],
        payload: dict[str, Any],
        t_ns: int | None = None,
    ) -> None:
        """One JSON message on ``topic`` whose channel schema is ``schema``."""
        data = json.dumps(payload, allow_nan=False, separators=(",", ":")).encode()
        self.write_json_bytes(topic, schema_name, schema, data, t_ns)

    def write_json_bytes(
        self,
        topic: str,
        schema_name: str,
        schema: dict[str, Any],
        data: bytes,
        t_ns: int | None = None,
    ) -> None:
        """:meth:`write_json` of a payload already encoded (UTF-8 JSON)."""
        if topic not in self._channels:
            sid = self._schema_id(
                schema_name, SCHEMA_ENCODING, json.dumps(inline_refs(schema)).encode()
            )
            self._channel_id(topic, JSON_ENCODING, sid)
        self._add(self._channels[topic], data, t_ns)

    def write_message(self, topic: str, message: Any, t_ns: int | None = None) -> None:
        """One foxglove-sdk message (protobuf) on ``topic``."""
        if topic not in self._channels:
            s = type(message).get_schema()
            sid = self._schema_id(s.name, s.encoding, bytes(s.data))
            self._channel_id(topic, s.encoding, sid)
        self._add(self._channels[topic], message.encode(), t_ns)

    def flush(self) -> None:
        if self._closed:
            return
        self._writer.flush()
        self._last_flush = time.monotonic()

    async def flush_periodically(self) -> None:
        """Flush at the interval until cancelled (a helper task of the run)."""
        while True:
            await asyncio.sleep(self.flush_interval / 2)
            if time.monotonic() - self._last_flush >= self.flush_interval:
                self.flush()

    def close(self) -> None:
        if self._closed:
            return
        self._writer.finish()
        self._file.close()
        self._closed = True

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
