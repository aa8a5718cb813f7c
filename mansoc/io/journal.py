"""The run journal: what a run tells its sinks, written to the MCAP recorder.

A :class:`Journal` is the one place the society's events leave the event loop's world: it takes
blackboard writes, agent statuses, attention switches and log lines, and writes each to its MCAP
topic (``/bb/<key>``, ``/agent/<name>``, ``/attention``, ``/log``, ``/summary``), redrawing the
3-D scene (``/scene``, ``/tf``) when the contacts, the fingers, the hand frame, the grip or a
regrasp change: at most every 33 ms (30 Hz) with the latest state (every blackboard write is on
its own topic anyway), every phase of a finger replacement, and the final state before the summary.
An agent's status that only counts one more step is coalesced the same way (at most every 50 ms
per agent, the latest count, flushed before the summary); a change of state, attention or error
goes out at once. Blackboard writes are encoded in batches (:meth:`Journal.drain`), written
before any other message, at every recorder flush, and at ``batch_size`` writes or
``BATCH_AGE`` seconds, so the file keeps the order of events. Further sinks (the bus bridge,
the live view) subscribe with :meth:`Journal.subscribe` and are told at once. A journal lives
on the event loop's thread (the bus hands its callbacks over to the loop).
"""

from __future__ import annotations

import asyncio
import functools
import json
import math
import time
from collections.abc import Callable
from typing import Any

from pydantic import BaseModel

from mansoc.io.bus import encode
from mansoc.io.proxies.commands import command_schema, reply_schema
from mansoc.io.recorder import Recorder
from mansoc.io.scene import SceneBuilder
from mansoc.society.agent import STATUS_PERIOD, AgentStatus
from mansoc.society.blackboard import Entry
from mansoc.society.messages import AttentionSwitch, LogLevel, LogLine, message_schema
from mansoc.society.state import KEYS, ContactsState, FingersState, HandFrameState

__all__ = [
    "AGENT_SCHEMA",
    "ATTENTION_SCHEMA",
    "LOG_SCHEMA",
    "SUMMARY_SCHEMA",
    "Journal",
    "entry_payload",
]


_META = {
    "t": {"type": "number", "description": "seconds since the run started (monotonic)"},
    "writer": {"type": "string"},
    "version": {"type": "integer"},
}


def entry_payload(entry: Entry, t0: float) -> dict[str, Any]:
    value = entry.value
    data = value.model_dump(mode="json") if isinstance(value, BaseModel) else value
    return {
        "t": entry.t_monotonic - t0,
        "writer": entry.writer,
        "version": entry.version,
        "value": data,
    }


_DRAWN = frozenset({"contacts", "fingers", "hand_frame", "equilibrium"})  # keys the scene shows


@functools.cache
def _writer_field(name: str) -> bytes:
    return b',"writer":' + json.dumps(name).encode() + b',"version":'


@functools.cache
def _entry_schema(key: str) -> dict[str, Any]:
    # Once per key (pydantic builds a schema afresh on every call): callers only read it.
    value = KEYS[key].model_json_schema()
    return {
        "title": f"mansoc.bb.{key}",
        "type": "object",
        "properties": {**_META, "value": value},
        "required": ["t", "writer", "version", "value"],
        "$defs": value.pop("$defs", {}),
    }


AGENT_SCHEMA = message_schema(AgentStatus, "mansoc.AgentStatus")
ATTENTION_SCHEMA = message_schema(AttentionSwitch, "mansoc.AttentionSwitch")
LOG_SCHEMA = message_schema(LogLine, "mansoc.Log")
SUMMARY_SCHEMA: dict[str, Any] = {
    "title": "mansoc.Summary",
    "type": "object",
    "properties": {
        "status": {
            "type": "string",
            "enum": [
                "satisfied",
                "converged",
                "iteration_limit",
                "completed",
                "aborted",
                "interrupted",
                "failed",
            ],
        },
        "reason": {"type": "string"},
        "iterations": {"type": "integer", "minimum": 0},
        "wall_s": {"type": "number"},
        "conditioning_s": {"type": "number"},
        "error_initial": {"type": "number", "minimum": 0},
        "error_final": {"type": "number", "minimum": 0},
        "epsilon_final": {"type": "number", "minimum": 0},
        "task_scale_final": {"type": ["number", "null"], "minimum": 0},
        "task_error": {"type": "string", "enum": ["distance", "paper"]},
        "rank_final": {"type": "integer"},
        "contacts": {"type": "array"},
        "hand_frame": {"type": ["object", "null"]},
        "arm": {
            "type": ["object", "null"],
            "properties": {
                "reaches": {"type": "boolean"},
                "joint_margin_deg": {"type": ["number", "null"]},
                "required_margin_deg": {"type": "number", "minimum": 0},
                "joints_deg": {"type": ["array", "null"], "items": {"type": "number"}},
            },
            "required": ["reaches", "joint_margin_deg"],
        },
        "fingers": {"type": "array"},
        "attention_switches": {"type": "array"},
        "messages_logged": {"type": "integer"},
        "sensed": {
            "type": ["object", "null"],
            "description": "a simulated hand's account of the object, from its release",
            "properties": {
                "samples": {"type": "integer", "minimum": 1},
                "object_drift_mm": {"type": "number", "minimum": 0},
                "object_rotation_deg": {"type": "number"},
                "height_loss_mm": {"type": "number"},
                "dropped": {"type": "boolean"},
                "max_cone_ratio": {"type": "number", "minimum": 0},
            },
            "required": [
                "object_drift_mm",
                "object_rotation_deg",
                "height_loss_mm",
                "dropped",
                "max_cone_ratio",
            ],
        },
    },
    "required": ["status", "reason", "iterations", "error_initial", "error_final"],
}

HW_SCHEMAS: dict[str, dict[str, Any]] = {
    "cmd": command_schema(),
    "reply": reply_schema(),
    "state": {
        "title": "mansoc.hw.State",
        "type": "object",
        "properties": {
            "device": {"type": "string"},
            "seq": {"type": "integer", "minimum": 1},
            "t": {"type": "number"},
            "busy": {"type": "boolean"},
            "received": {"type": "integer", "minimum": 0},
            "rejected": {"type": "integer", "minimum": 0},
            "executed": {"type": "integer", "minimum": 0},
        },
        "required": ["device", "seq", "t", "busy", "rejected", "executed"],
    },
}

Subscriber = Callable[[str, dict[str, Any]], None]
EncodedSubscriber = Callable[[str, bytes], None]  # a blackboard write's JSON, as recorded


# Blackboard writes are encoded and written in batches: one after another, the encoder and the
# writer stay in the cache, where interleaved with the planner each write cost twice as much.
# A batch is written before any other message (the file keeps the order of events), at every
# flush (a killed run loses no more than before), and when it holds ``Journal.batch_size``
# writes or spans BATCH_AGE seconds. BATCH keeps a 1 kHz loop's stall a fraction of a cycle;
# while the planner runs (bursts of writes, no deadline) a run raises it to PLANNING_BATCH.
BATCH = 16
PLANNING_BATCH = 256
BATCH_AGE = 0.05  # s

SCENE_PERIOD = 1 / 30  # s: the 3-D scene is a view, redrawn at up to 30 Hz (all states are in /bb)
# s: an agent's status that only counts another step goes out at most at 20 Hz, with the latest
# count; any other change (state, attention, error) goes out at once.
AGENT_PERIOD = STATUS_PERIOD  # the rate the agent base keeps to itself


def _beyond_steps(status: AgentStatus) -> tuple[Any, ...]:
    """What a status says besides its step count."""
    return (status.state, status.has_attention, status.last_error)


def _loop_running() -> bool:
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return False
    return True


class Journal:
    """Writes a run's events to the recorder (and tells subscribers)."""

    def __init__(self, recorder: Recorder, scene: SceneBuilder, t0: float | None = None) -> None:
        self.recorder = recorder
        self.scene = scene
        self.t0 = time.monotonic() if t0 is None else t0
        self._subscribers: list[Subscriber] = []
        self._bb_subscribers: list[Subscriber] = []  # told of blackboard writes as dicts
        self._encoded: list[EncodedSubscriber] = []
        self._latest: dict[str, Any] = {}
        self._draw_pending = False
        self._agents: dict[str, tuple[tuple[Any, ...], float]] = {}  # what went out, when
        self._agents_pending: dict[str, AgentStatus] = {}
        self._last_draw = -math.inf
        self._bb_channels: dict[str, tuple[str, str, dict[str, Any]]] = {}
        self._batch: list[tuple[Entry, bytes | None]] = []  # bytes: encoded already
        self.batch_size = BATCH  # writes held at most (PLANNING_BATCH while planning)
        recorder.before_flush(self.drain)
        for key in KEYS:  # the schemas' encodings, before the run (pydantic takes ~0.5 ms each)
            recorder.prepare_schema(f"mansoc.bb.{key}", _entry_schema(key))

    def subscribe(self, fn: Subscriber, *, blackboard: bool = True) -> None:
        """Tell ``fn`` every event (``blackboard=False``: every event but blackboard writes)."""
        self._subscribers.append(fn)
        if blackboard:
            self._bb_subscribers.append(fn)

    def subscribe_encoded(self, fn: EncodedSubscriber) -> None:
        """Tell ``fn`` every blackboard write as the JSON bytes the MCAP gets: encoded once,
        for the recorder and the bus alike (a 500 Hz hand state is not encoded twice)."""
        self._encoded.append(fn)

    def _tell(self, topic: str, payload: dict[str, Any]) -> None:
        for fn in self._subscribers:
            fn(topic, payload)

    def now(self) -> float:
        return time.monotonic() - self.t0

    def blackboard(self, entry: Entry) -> None:
        """Record a blackboard write: into the batch (written at the latest by the next
        message of another kind, the next flush, ``batch_size`` writes or ``BATCH_AGE``
        seconds), or at once when no event loop runs."""
        key = entry.key
        batch = self._batch
        data = None
        if self._encoded:
            data = self._entry_json(entry)
            topic = f"/bb/{key}"
            for encoded in self._encoded:
                encoded(topic, data)
        batch.append((entry, data))
        if (
            len(batch) >= self.batch_size
            or entry.t_monotonic - batch[0][0].t_monotonic >= BATCH_AGE
            or not _loop_running()
        ):
            self.drain()
        self._latest[key] = entry.value
        if self._bb_subscribers:
            payload = entry_payload(entry, self.t0)
            for fn in self._bb_subscribers:
                fn(f"/bb/{key}", payload)
        if key == "regrasp":  # every phase of a replacement gets its own scene
            self._draw_pending = False
            self.draw()
        elif key in _DRAWN or (key == "hw_hand" and "object_pose" in entry.value.data):
            self._draw_soon()

    def drain(self) -> None:
        """Write the batched blackboard writes (in the order they were made)."""
        if not self._batch:
            return
        batch, self._batch = self._batch, []  # a flush while writing finds nothing left
        channels, write = self._bb_channels, self.recorder.write_json_bytes
        for entry, data in batch:
            key = entry.key
            channel = channels.get(key)
            if channel is None:
                channel = (f"/bb/{key}", f"mansoc.bb.{key}", _entry_schema(key))
                channels[key] = channel
            topic, name, schema = channel
            encoded = self._entry_json(entry) if data is None else data
            write(topic, name, schema, encoded, int(entry.t_wall * 1e9))

    def _entry_json(self, entry: Entry) -> bytes:
        """A blackboard write as its MCAP message: ``{"t", "writer", "version", "value"}``."""
        value = entry.value
        serializer = getattr(type(value), "__pydantic_serializer__", None)
        if serializer is None:
            return encode(entry_payload(entry, self.t0))
        # pydantic's own encoder, straight to bytes: several times faster than model_dump
        # + json.dumps (states are finite by model). The envelope by hand, joined once:
        # float repr is what json.dumps writes.
        return b"".join(
            (
                b'{"t":',
                repr(entry.t_monotonic - self.t0).encode(),
                _writer_field(entry.writer),
                str(int(entry.version)).encode(),
                b',"value":',
                serializer.to_json(value),
                b"}",
            )
        )

    def _draw_soon(self) -> None:
        """Redraw at most every ``SCENE_PERIOD`` seconds, always with the latest state."""
        if self._draw_pending:
            return
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:
            self.draw()
            return
        self._draw_pending = True
        wait = self._last_draw + SCENE_PERIOD - time.monotonic()
        if wait <= 0:
            loop.call_soon(self.flush_scene)
        else:
            loop.call_later(wait, self.flush_scene)

    def flush_scene(self) -> None:
        """Draw a pending scene now (the final state, before the summary)."""
        if self._draw_pending:
            self._draw_pending = False
            self.draw()

    def draw(self) -> None:
        self.drain()
        self._last_draw = time.monotonic()
        t_ns = time.time_ns()
        contacts: ContactsState | None = self._latest.get("contacts")
        fingers: FingersState | None = self._latest.get("fingers")
        hand: HandFrameState | None = self._latest.get("hand_frame")
        hw = self._latest.get("hw_hand")
        sensed = hw.data if hw is not None and "object_pose" in hw.data else None
        scene = self.scene.update(
            t_ns,
            contacts,
            fingers,
            self._latest.get("equilibrium"),
            self._latest.get("regrasp"),
            sensed,
        )
        self.recorder.write_message("/scene", scene, t_ns)
        self.recorder.write_message("/tf", self.scene.transforms(t_ns, hand, sensed), t_ns)

    def agent(self, status: AgentStatus) -> None:
        """Record an agent's status; one that only counts another step is coalesced (at most
        every ``AGENT_PERIOD`` seconds per agent, always the latest)."""
        sent = self._agents.get(status.name)
        if sent is not None and sent[0] == _beyond_steps(status):
            wait = sent[1] + AGENT_PERIOD - time.monotonic()
            if wait > 0:
                if status.name not in self._agents_pending:
                    try:
                        asyncio.get_running_loop().call_later(wait, self._flush_agent, status.name)
                    except RuntimeError:  # no loop: nothing would flush it later
                        self._write_agent(status)
                        return
                self._agents_pending[status.name] = status
                return
        self._write_agent(status)

    def _flush_agent(self, name: str) -> None:
        status = self._agents_pending.get(name)
        if status is not None:
            self._write_agent(status)

    def flush(self) -> None:
        """Write everything coalesced: pending agent statuses and the scene (before the
        summary)."""
        for name in list(self._agents_pending):
            self._flush_agent(name)
        self.flush_scene()
        self.drain()

    def _write_agent(self, status: AgentStatus) -> None:
        self.drain()
        self._agents_pending.pop(status.name, None)
        self._agents[status.name] = (_beyond_steps(status), time.monotonic())
        payload = {"t": self.now(), **status.to_json()}
        self.recorder.write_json(
            f"/agent/{status.name}", "mansoc.AgentStatus", AGENT_SCHEMA, payload
        )
        self._tell(f"/agent/{status.name}", payload)

    def attention(self, switch: AttentionSwitch) -> None:
        self.drain()
        payload = switch.to_json()
        self.recorder.write_json("/attention", "mansoc.AttentionSwitch", ATTENTION_SCHEMA, payload)
        self._tell("/attention", payload)

    def log(self, level: LogLevel, source: str, message: str, traceback: str | None = None) -> None:
        self.drain()
        line = LogLine(
            t=self.now(), level=level, source=source, message=message, traceback=traceback
        )
        payload = line.to_json()
        self.recorder.write_json("/log", "mansoc.Log", LOG_SCHEMA, payload)
        self._tell("/log", payload)

    def hardware(
        self, device: str, kind: str, payload: dict[str, Any], raw: bytes | None = None
    ) -> None:
        """A proxy command, reply or state sample on ``/hw/<device>/<kind>`` (``raw``: the
        payload as the proxy encoded it, written as it came)."""
        self.drain()
        topic = f"/hw/{device}/{kind}"
        schema = HW_SCHEMAS[kind]
        if raw is None:
            self.recorder.write_json(topic, schema["title"], schema, payload)
        else:
            self.recorder.write_json_bytes(topic, schema["title"], schema, raw)
        self._tell(topic, payload)

    def summary(self, summary: dict[str, Any]) -> None:
        self.drain()
        self.recorder.write_json("/summary", "mansoc.Summary", SUMMARY_SCHEMA, summary)
        self._tell("/summary", summary)
