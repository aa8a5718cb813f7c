"""The MCAP recorder: every blackboard write, agent status, attention switch and log line.

The file is written by foxglove-sdk's MCAP writer (Rust; ~1 µs a message where the pure-Python
``mcap`` writer takes ~6–10 µs — most of the journal's cost in the planning and control loops);
the ``mcap`` package reads it back (:mod:`mansoc.io.replay`).

JSON channels carry a JSON Schema (``jsonschema`` encoding, ``$ref``s inlined so any viewer can
use it) so Foxglove decodes them; the 3-D scene (``/scene``, ``/tf``) is protobuf, built with the
foxglove-sdk message classes, whose schemas they supply. The experiment YAML goes in as
metadata. The file is flushed at least every ``flush_interval`` seconds — on writes, and by
:meth:`Recorder.flush_periodically` while the run is quiet — and a flush ends the chunk, so a
chunk holds at most half a second of the run (the size limit, 1 MB as mcap's default, only
bounds a burst) and a killed run loses at most its last second. ``close`` writes the summary
section; a file without it can still be read record by record.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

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


_ENCODED: dict[str, bytes] = {}


def _encoded(name: str, schema: dict[str, Any]) -> bytes:
    # A schema name stands for one schema (the blackboard key's state type): each run's file
    # registers the same few, so their encoding is made once per process.
    data = _ENCODED.get(name)
    if data is None:
        data = json.dumps(inline_refs(schema)).encode()
        _ENCODED[name] = data
    return data


class Recorder:
    """Writes one run's MCAP file."""

    def __init__(
        self,
        path: Path,
        *,
        metadata: dict[str, dict[str, str]] | None = None,
        flush_interval: float = 0.5,
        chunk_size: int = 1024 * 1024,
    ) -> None:
        self.path = path
        # A context of its own: the channels go to this file and to no other sink of the
        # process (a run's live view is added to this context, see io/live.py).
        self._context = foxglove.Context()
        # zstd at level 1 on one worker thread of the writer's own: the run's thread only
        # hands the bytes over (~1 µs a message, half of LZ4's in-line compression) and the
        # file is ~4x smaller than LZ4's; a chunk's end waits for the worker (~0.8 ms for a
        # fig10 run's chunk). Foxglove and the mcap tools read it.
        options = MCAPWriteOptions(
            compression=MCAPCompression.Zstd,
            compression_level=1,
            compression_threads=1,
            chunk_size=chunk_size,
            profile="",
        )
        self._writer = foxglove.open_mcap(
            path, allow_overwrite=True, context=self._context, writer_options=options
        )
        for name, data in (metadata or {}).items():
            self._writer.write_metadata(name, data)
        self._channels: dict[str, foxglove.Channel] = {}
        self.messages = 0
        self.flush_interval = flush_interval
        self._last_flush = time.monotonic()
        self._closed = False
        self._before_flush: list[Callable[[], None]] = []
        self._writer.flush()

    @property
    def context(self) -> foxglove.Context:
        """The foxglove context every channel of the run logs into (the file is one sink of
        it; a live view's server can be another)."""
        return self._context

    def before_flush(self, fn: Callable[[], None]) -> None:
        """Call ``fn`` before every flush and before closing (a writer that holds messages
        back, the journal's batch, hands them over there)."""
        self._before_flush.append(fn)

    def prepare_schema(self, name: str, schema: dict[str, Any]) -> None:
        """Encode a JSON schema ahead of its first message (kept for the process)."""
        _encoded(name, schema)

    def _channel(self, topic: str, encoding: str, schema: foxglove.Schema) -> foxglove.Channel:
        channel = foxglove.Channel(
            topic, message_encoding=encoding, schema=schema, context=self._context
        )
        self._channels[topic] = channel
        return channel

    def _add(self, channel: foxglove.Channel, data: bytes, t_ns: int | None) -> None:
        if self._closed:
            return
        channel.base.log(data, time.time_ns() if t_ns is None else t_ns, None)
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
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._channel(
                topic,
                JSON_ENCODING,
                foxglove.Schema(
                    name=schema_name,
                    encoding=SCHEMA_ENCODING,
                    data=_encoded(schema_name, schema),
                ),
            )
        self._add(channel, data, t_ns)

    def write_message(self, topic: str, message: Any, t_ns: int | None = None) -> None:
        """One foxglove-sdk message (protobuf) on ``topic``."""
        channel = self._channels.get(topic)
        if channel is None:
            schema = type(message).get_schema()  # a foxglove.Schema already
            channel = self._channel(topic, schema.encoding, schema)
        self._add(channel, message.encode(), t_ns)

    def flush(self) -> None:
        if self._closed:
            return
        for fn in self._before_flush:
            fn()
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
        for fn in self._before_flush:
            fn()
        for channel in self._channels.values():
            channel.close()
        self._writer.close()
        self._closed = True

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
