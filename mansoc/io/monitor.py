"""``mansoc monitor``: a live terminal view of a run on the bus (live or replayed).

It subscribes to ``<prefix>/run/<run>/**`` (every run when no id is given) and to the proxies'
``<prefix>/hw/*/state``, folds what arrives into a :class:`MonitorState` and redraws it with rich:
the run's iteration (and actuation step), the agents and their states, who has the attention, the
task error over time (a sparkline), each finger's index, the contacts, the hardware state and
rejected commands. On a terminal the view is live; otherwise (a pipe, a log) it prints the view
once at the end.

Joining late is the normal case: whenever a run's liveliness token appears (at once, for the runs
already going), the monitor asks the run's queryable for the latest payload of every key and
shows those it has not had live yet, so a monitor started mid-run shows where the run is within
one round trip.
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass, field
from typing import Any

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from mansoc.io.bus import AsyncBus, BusConfig

__all__ = ["MonitorState", "monitor"]

_SPARK = "▁▂▃▄▅▆▇█"
# Writers whose states count the conditioning's iterations (the actuation's count its steps).
_CONDITIONING = frozenset({"conditioning", "object", "hand", "finger"})


def _eps(value: float | None) -> str:
    """Epsilon as shown: ``-`` for the states between stalls, which carry none."""
    return "-" if value is None else f"{value:.3g}"


def sparkline(values: list[float], width: int = 40) -> str:
    vals = [v for v in values[-width:] if math.isfinite(v)]
    if not vals:
        return ""
    lo, hi = min(vals), max(vals)
    span = hi - lo or 1.0
    return "".join(_SPARK[min(7, int((v - lo) / span * 7.999))] for v in vals)


@dataclass
class MonitorState:
    """What the monitor knows of the runs it watches."""

    runs: set[str] = field(default_factory=set)
    agents: dict[str, dict[str, Any]] = field(default_factory=dict)
    attention: dict[str, Any] | None = None
    errors: list[float] = field(default_factory=list)
    task_error: dict[str, Any] | None = None
    phase: dict[str, Any] | None = None
    fingers: list[dict[str, Any]] = field(default_factory=list)
    contacts: list[dict[str, Any]] = field(default_factory=list)
    hardware: dict[str, dict[str, Any]] = field(default_factory=dict)
    summary: dict[str, Any] | None = None
    iteration: int | None = None  # the conditioning's (a regrasp's starts again)
    step: int | None = None  # the actuation's
    regrasp: str | None = None  # the latest finger replacement
    messages: int = 0
    seen: set[str] = field(default_factory=set)

    def apply(self, key: str, payload: Any, *, latest: bool = False) -> None:
        """Fold one message in; ``latest`` (a queried latest value) only where nothing newer
        has come live."""
        if not isinstance(payload, dict) or (latest and key in self.seen):
            return
        self.seen.add(key)
        self.messages += 1
        parts = key.split("/")
        if "hw" in parts and parts[-1] == "state":
            self.hardware[parts[-2]] = payload
            return
        if len(parts) < 4 or parts[1] != "run":
            return
        self.runs.add(parts[2])
        kind = parts[3]
        if kind == "agent":
            self.agents[parts[-1]] = payload
        elif kind == "attention":
            self.attention = payload
        elif kind == "summary":
            self.summary = payload
        elif kind == "bb" and len(parts) >= 5:
            value = payload.get("value", {})
            name = parts[4]
            if payload.get("writer") in _CONDITIONING and "iteration" in value:
                it = int(value["iteration"])
                self.iteration = max(self.iteration or 0, it) if latest else it
            if name == "actuation":
                self.step = int(value.get("step", 0))
            elif name == "regrasp":
                self.regrasp = f"{value.get('number')} ({value.get('phase')} {value.get('finger')})"
            if name == "task_error":
                self.task_error = value
                self.errors.append(float(value.get("error", math.nan)))
            elif name == "phase":
                self.phase = value
            elif name == "fingers":
                self.fingers = value.get("fingers", [])
            elif name == "contacts":
                self.contacts = value.get("contacts", [])
            elif name.startswith("hw_"):
                self.hardware[name[3:]] = {
                    **value.get("data", {}),
                    **{k: value.get(k) for k in ("seq", "busy", "rejected", "executed")},
                }

    def render(self) -> Group:
        head = Text.assemble(
            ("mansoc monitor ", "bold"),
            ", ".join(sorted(self.runs)) or "(waiting)",
            f"  messages {self.messages}",
        )
        parts: list[Any] = [head]
        if self.iteration is not None or self.step is not None:
            where = f"iteration {self.iteration if self.iteration is not None else '-'}"
            if self.step is not None:
                where += f"  actuation step {self.step}"
            if self.regrasp is not None:
                where += f"  regrasp {self.regrasp}"
            parts.append(Text(where))
        if self.attention:
            a = self.attention
            to, was = a.get("to") or "(nobody)", a.get("from") or "(nobody)"
            parts.append(
                Text(
                    f"attention: {to} (from {was}: {a.get('cause')}, "
                    f"{1e3 * float(a.get('latency_s', 0)):.3f} ms)"
                )
            )
        if self.task_error:
            te = self.task_error
            parts.append(
                Text(
                    f"task error {te.get('error', math.nan):.4g}  rank {te.get('rank')}  "
                    f"epsilon {_eps(te.get('epsilon'))}  "
                    f"phase {(self.phase or {}).get('phase', '-')}  {sparkline(self.errors)}"
                )
            )
        if self.agents:
            t = Table(title="agents")
            for col in ("agent", "state", "attention", "steps", "last error"):
                t.add_column(col)
            for name, a in sorted(self.agents.items()):
                t.add_row(
                    name,
                    str(a.get("state")),
                    "●" if a.get("has_attention") else "",
                    str(a.get("steps")),
                    str(a.get("last_error") or ""),
                )
            parts.append(t)
        if self.fingers or self.contacts:
            t = Table(title="contacts and fingers")
            for col in ("contact", "u (deg)", "v", "finger", "reaches", "index"):
                t.add_column(col)
            by_contact = {f.get("contact"): f for f in self.fingers}
            for c in self.contacts:
                f = by_contact.get(c.get("name"), {})
                t.add_row(
                    str(c.get("name")),
                    f"{math.degrees(c.get('u', 0.0)):.2f}",
                    f"{c.get('v', 0.0):.4f}",
                    str(c.get("finger") or "-"),
                    "-" if not f else ("yes" if f.get("reachable") else "no"),
                    "-" if not f else f"{f.get('index', 0.0):.3e}",
                )
            parts.append(t)
        if self.hardware:
            t = Table(title="hardware")
            for col in ("device", "seq", "busy", "executed", "rejected", "detail"):
                t.add_column(col)
            for name, h in sorted(self.hardware.items()):
                detail = ""
                if "q_deg" in h:
                    detail = "q " + " ".join(f"{x:.1f}" for x in h["q_deg"])
                elif "fingers" in h:
                    detail = " ".join(f"{f['name']}:{f['contact']}" for f in h["fingers"])
                t.add_row(
                    name,
                    str(h.get("seq")),
                    str(h.get("busy")),
                    str(h.get("executed")),
                    str(h.get("rejected")),
                    detail,
                )
            parts.append(t)
        if self.summary:
            s = self.summary
            parts.append(Text(f"summary: {s.get('status')} — {s.get('reason')}", style="bold"))
        return Group(*parts)


async def monitor(
    config: BusConfig,
    run: str | None = None,
    *,
    duration: float | None = None,
    until_summary: bool = False,
    console: Console | None = None,
) -> MonitorState:
    """Watch until interrupted, ``duration`` seconds, or (with ``until_summary``) the summary."""
    out = console or Console()
    state = MonitorState()
    bus = AsyncBus.open(config)
    done = asyncio.Event()

    def on_sample(key: str, payload: Any) -> None:
        state.apply(key, payload)
        if until_summary and state.summary is not None:
            done.set()

    def on_latest(key: str, payload: Any) -> None:
        state.apply(key, payload, latest=True)

    def on_alive(key: str, alive: bool) -> None:
        if alive:  # a run going (or just started): its latest state, then the live stream
            bus.query(key.removesuffix("/alive") + "/**", on_latest)

    try:
        bus.subscribe(bus.keys.run(run or "*", "**"), on_sample)
        bus.subscribe(bus.keys.hw("*", "state"), on_sample)
        bus.watch_liveliness(bus.keys.run_alive(run or "*"), on_alive)
        deadline = None if duration is None else time.monotonic() + duration
        live = Live(state.render(), console=out, auto_refresh=False) if out.is_terminal else None
        if live is not None:
            live.start()
        try:
            while not done.is_set():
                if deadline is not None and time.monotonic() > deadline:
                    break
                await asyncio.sleep(0.2)
                if live is not None:
                    live.update(state.render(), refresh=True)
        finally:
            if live is not None:
                live.stop()
        if live is None:
            out.print(state.render())
    finally:
        bus.close()
    return state
