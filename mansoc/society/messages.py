"""The society's messages besides blackboard entries: agent statuses, attention switches, log lines.

Each is a frozen pydantic model, like the entries (:mod:`mansoc.society.state`): the journal
writes it to MCAP under the JSON Schema pydantic derives from it (:func:`message_schema`, with
the record's time ``t`` where the model has none), the bus bridge publishes the same JSON, and
what is written is what the model validates — a status with a state outside
:class:`AgentState` cannot be built.
"""

from __future__ import annotations

import functools
from enum import StrEnum
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "AgentState",
    "AgentStatus",
    "AttentionSwitch",
    "LogLevel",
    "LogLine",
    "Message",
    "message_schema",
]

LogLevel = Literal["debug", "info", "warning", "error"]


class Message(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)

    def to_json(self) -> dict[str, Any]:
        """The message as JSON (fields under their wire names)."""
        return self.model_dump(mode="json", by_alias=True)


class AgentState(StrEnum):
    """Where an agent is in its life: waiting for work or the attention, working, preempted
    (its attention revoked), done, or failed (its last error says why)."""

    IDLE = "idle"
    WORKING = "working"
    PREEMPTED = "preempted"
    DONE = "done"
    FAILED = "failed"


class AgentStatus(Message):
    """What an agent publishes about itself on ``/agent/<name>``."""

    name: str
    state: AgentState
    has_attention: bool
    steps: int = Field(ge=0)
    priority: int
    resources: tuple[str, ...] = ()
    last_error: str | None = None


class AttentionSwitch(Message):
    """One change of attention: from whom, to whom, why, and how long it took to take effect."""

    t: float = Field(description="seconds since the scheduler's start")
    from_agent: str | None = Field(alias="from")
    to_agent: str | None = Field(alias="to")
    cause: str
    latency_s: float = Field(ge=0)


class LogLine(Message):
    """A line of the run's log on ``/log``."""

    t: float
    level: LogLevel
    source: str
    message: str
    traceback: str | None = None


@functools.cache
def message_schema(model: type[Message], title: str) -> dict[str, Any]:
    """``model``'s JSON Schema as a record's (its wire names, the time ``t`` added where the
    model has none, no other key allowed), under ``title``."""
    schema = model.model_json_schema(by_alias=True)
    defs = schema.get("$defs", {})
    # Inlined (viewers read plain properties more readily than references).
    props = {
        k: defs[v["$ref"].split("/")[-1]] if "$ref" in v else v
        for k, v in schema["properties"].items()
    }
    required = list(schema.get("required", []))
    if "t" not in props:
        props = {"t": {"type": "number"}, **props}
        required = ["t", *required]
    out: dict[str, Any] = {
        "title": title,
        "type": "object",
        "properties": props,
        "required": required,
        "additionalProperties": False,
    }
    return out
