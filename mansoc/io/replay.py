"""Reading a run back from its MCAP file: the blackboard timeline and the run's story.

:func:`read_run` streams the file record by record, so a file cut short by a killed process
yields every message up to the damage (``complete`` is then ``False``). :func:`story` rebuilds the
run from the blackboard timeline alone — phases, attention switches, the final state — which is
what ``mansoc replay`` prints and what must agree with ``summary.json``.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from mansoc.errors import MansocError

__all__ = [
    "Published",
    "RecordedMessage",
    "RunLog",
    "publish_replay",
    "publish_run",
    "read_run",
    "recover",
    "replay_topic_key",
    "story",
]


class ReplayError(MansocError):
    """A file that is not an MCAP run log at all."""


@dataclass(frozen=True)
class RecordedMessage:
    topic: str
    log_time_ns: int
    encoding: str
    schema_name: str
    data: Any  # dict for JSON channels, bytes otherwise
    sequence: int


@dataclass
class RunLog:
    messages: list[RecordedMessage] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    schemas: dict[str, tuple[str, str, bytes]] = field(default_factory=dict)  # topic -> schema
    complete: bool = False

    def topic(self, name: str) -> list[RecordedMessage]:
        return [m for m in self.messages if m.topic == name]

    def values(self, key: str) -> list[dict[str, Any]]:
        """The successive values of blackboard key ``key``."""
        return [m.data["value"] for m in self.messages if m.topic == f"/bb/{key}"]

    def last(self, key: str) -> dict[str, Any] | None:
        vals = self.values(key)
        return vals[-1] if vals else None

    def last_topic(self, name: str) -> dict[str, Any] | None:
        """The last message on topic ``name`` (``/summary``), or None."""
        found = self.topic(name)
        return found[-1].data if found else None


def read_run(path: Path) -> RunLog:
    """Every message of ``path`` that can be read; ``complete`` when the file ended properly."""
    log = RunLog()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    try:
        fh = path.open("rb")
    except OSError as exc:
        raise ReplayError(f"{path}: cannot read: {exc.strerror or exc}") from None
    with fh:
        try:
            for record in StreamReader(fh, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Metadata):
                    log.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Message):
                    ch = channels.get(record.channel_id)
                    if ch is None:
                        continue
                    sc = schemas.get(ch.schema_id)
                    data: Any = record.data
                    if ch.message_encoding == "json":
                        data = json.loads(record.data)
                    name = sc.name if sc else ""
                    if sc is not None and ch.topic not in log.schemas:
                        log.schemas[ch.topic] = (sc.name, sc.encoding, bytes(sc.data))
                    log.messages.append(
                        RecordedMessage(
                            ch.topic,
                            record.log_time,
                            ch.message_encoding,
                            name,
                            data,
                            record.sequence,
                        )
                    )
            log.complete = True
        except (
            McapError,
            EOFError,
            ValueError,
            OSError,
            KeyError,
            IndexError,
            struct.error,
        ) as exc:
            # A file cut short (a killed run) ends anywhere, even inside a record's header.
            if not log.messages and not log.metadata:
                why = str(exc) or ("empty file" if path.stat().st_size == 0 else type(exc).__name__)
                raise ReplayError(f"{path}: not a readable MCAP file ({why})") from None
    return log


def story(log: RunLog) -> dict[str, Any]:
    """The run reconstructed from the blackboard timeline and the attention switches."""
    errors = log.values("task_error")
    phases = [
        {"iteration": p["iteration"], "phase": p["phase"], "reason": p["reason"]}
        for p in log.values("phase")
    ]
    cond = log.last("conditioning")
    contacts = log.last("contacts")
    fingers = log.last("fingers")
    hand = log.last("hand_frame")
    failures = [m.data for m in log.topic("/log") if m.data.get("level") == "error"]
    switches = [m.data for m in log.topic("/attention")]
    halts = [sw for sw in switches if sw.get("to") == "halt"]
    status = cond["status"] if cond else "failed"
    reason = cond["reason"] if cond else (failures[0]["message"] if failures else "")
    completed = [
        sw for sw in switches if str(sw.get("cause", "")).startswith("actuation completed: ")
    ]
    regrasp_failures = [f for f in failures if f.get("source") == "regrasp"]
    summary = log.last_topic("/summary")
    if summary is not None and summary.get("status"):
        status, reason = summary["status"], summary.get("reason", "")  # the run's own verdict
    elif halts:
        cause = str(halts[0]["cause"])
        status = "interrupted" if cause.startswith("interrupted") else "aborted"
        reason = cause
    elif regrasp_failures:
        status, reason = "aborted", regrasp_failures[0]["message"]
    elif completed:
        status, reason = "completed", completed[-1]["cause"].removeprefix("actuation completed: ")
    elif failures and status in ("running", "satisfied", "converged", "iteration_limit"):
        status, reason = "failed", failures[0]["message"]
    return {
        "name": log.metadata.get("experiment", {}).get("name"),
        "complete": log.complete,
        "status": status,
        "reason": reason,
        "iterations": cond["iteration"] if cond else 0,
        "error_initial": errors[0]["error"] if errors else None,
        "error_final": errors[-1]["error"] if errors else None,
        "rank_final": errors[-1]["rank"] if errors else None,
        "epsilon_final": next(
            (e["epsilon"] for e in reversed(errors) if e.get("epsilon") is not None), None
        ),
        "phases": phases,
        "attention_switches": switches,
        "contacts": contacts["contacts"] if contacts else [],
        "fingers": fingers["fingers"] if fingers else [],
        "hand_frame": hand,
        "messages": len(log.messages),
        "failures": failures,
    }


def recover(src: Path, dst: Path) -> tuple[int, bool]:
    """Rewrite every readable message of ``src`` (perhaps cut short) into a complete ``dst``.

    Returns ``(messages, src_was_complete)``. Schemas, channels and metadata are kept.
    """
    from mcap.writer import CompressionType, Writer

    log = read_run(src)
    tmp = dst.with_name(dst.name + ".part")
    with tmp.open("wb") as fh:
        writer = Writer(fh, compression=CompressionType.ZSTD)
        writer.start(profile="", library="mansoc-recover")
        for meta_name, meta in log.metadata.items():
            writer.add_metadata(meta_name, meta)
        schema_ids: dict[str, int] = {}
        channel_ids: dict[str, int] = {}
        for m in log.messages:
            if m.topic not in channel_ids:
                name, encoding, schema = log.schemas.get(m.topic, (m.schema_name, "", b""))
                if name not in schema_ids:
                    schema_ids[name] = writer.register_schema(
                        name=name, encoding=encoding, data=schema
                    )
                channel_ids[m.topic] = writer.register_channel(
                    topic=m.topic, message_encoding=m.encoding, schema_id=schema_ids[name]
                )
            payload = (
                json.dumps(m.data, separators=(",", ":")).encode()
                if m.encoding == "json"
                else bytes(m.data)
            )
            writer.add_message(
                channel_id=channel_ids[m.topic],
                log_time=m.log_time_ns,
                data=payload,
                publish_time=m.log_time_ns,
                sequence=m.sequence,
            )
        writer.finish()
    tmp.replace(dst)
    return len(log.messages), log.complete


def replay_topic_key(prefix: str, run_id: str, topic: str) -> str:
    """Where a recorded topic goes on the bus in a replay (hardware under the run, too)."""
    return "/".join((prefix, "run", run_id, *topic.strip("/").split("/")))


def publish_run(
    log: RunLog,
    publish: Any,
    run_id: str,
    *,
    prefix: str = "mansoc",
    speed: float = 1.0,
    sleep: Any = None,
) -> int:
    """Put a recorded run back on the bus with its original timing (scaled by ``speed``).

    ``publish(key, payload)`` sends one JSON message; returns how many were sent.
    """
    import time as _time

    wait = sleep or _time.sleep
    msgs = [m for m in log.messages if m.encoding == "json"]
    if not msgs:
        return 0
    t0 = msgs[0].log_time_ns
    start = _time.monotonic()
    for m in msgs:
        due = (m.log_time_ns - t0) / 1e9 / speed
        delay = due - (_time.monotonic() - start)
        if delay > 0:
            wait(delay)
        publish(replay_topic_key(prefix, run_id, m.topic), m.data)
    return len(msgs)


@dataclass(frozen=True)
class Published:
    """What a replay put on the bus: how many messages, and whether anyone was subscribed."""

    messages: int
    subscribed: bool


def publish_replay(
    log: RunLog, config: Any, run_id: str, *, speed: float = 1.0, delay: float = 1.0
) -> Published:
    """Open a session per ``config`` (a BusConfig), announce the replayed run, wait up to
    ``delay`` seconds for a subscriber, and publish it (answering late joiners' queries as a
    live run does)."""
    from mansoc.io.bridge import RunPublisher
    from mansoc.io.bus import Keys, open_session

    session = open_session(config)
    publisher = None
    try:
        publisher = RunPublisher(session, Keys(config.prefix), run_id)
        early = publisher.wait_for_subscriber(delay)
        sent = publish_run(log, publisher.put, run_id, prefix=config.prefix, speed=speed)
        return Published(sent, early or publisher.subscribed())
    finally:
        if publisher is not None:
            publisher.close()
        session.close()
