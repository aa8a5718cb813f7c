"""Terminal output of runs (rich): the live view while running and the result tables.

The live view subscribes to the run journal and redraws at most ten times a second, on stderr,
and only when stderr is a terminal; the result table and the replay story go to stdout.
"""

from __future__ import annotations

import math
import time
from typing import Any

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

__all__ = ["LiveView", "print_story", "print_summary"]


class LiveView:
    """A short live view of a conditioning run: iteration, phase, error, hand, fingers."""

    def __init__(self, name: str, console: Console | None = None) -> None:
        self.console = console or Console(stderr=True)
        self.name = name
        self.enabled = self.console.is_terminal
        self._state: dict[str, Any] = {}
        self._live: Live | None = None
        self._last = 0.0

    def __enter__(self) -> LiveView:
        if self.enabled:
            self._live = Live(
                self._render(), console=self.console, transient=True, auto_refresh=False
            )
            self._live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.__exit__(None, None, None)

    def __call__(self, topic: str, payload: dict[str, Any]) -> None:
        if not topic.startswith("/bb/"):
            return
        self._state[topic[4:]] = payload["value"]
        now = time.monotonic()
        if self._live is not None and now - self._last > 0.1:
            self._last = now
            self._live.update(self._render(), refresh=True)

    def _render(self) -> Group:
        s = self._state
        err = s.get("task_error") or {}
        phase = s.get("phase") or {}
        hand = s.get("hand_score") or {}
        iteration = max(
            (v.get("iteration", 0) for v in s.values() if isinstance(v, dict)), default=0
        )
        head = Text.assemble(
            (f"{self.name} ", "bold"),
            f"iteration {iteration}  phase {phase.get('phase', 'start')}  ",
            f"task error {err.get('error', float('nan')):.4g}  rank {err.get('rank', '-')}  ",
            f"epsilon {'-' if err.get('epsilon') is None else format(err['epsilon'], '.3g')}",
        )
        parts: list[Any] = [head]
        if hand:
            parts.append(Text(f"hand {hand['phase']}: score {hand['score']:.4g}"))
        fingers = (s.get("fingers") or {}).get("fingers", [])
        if fingers:
            parts.append(
                Text(
                    "  ".join(
                        f"{f['name']} {'✓' if f['reachable'] else '✗'} {f['index']:.2e}"
                        for f in fingers
                    )
                )
            )
        return Group(*parts)


def _fmt(x: Any, spec: str = ".4g") -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return format(x, spec) if isinstance(x, int | float) else str(x)


def print_summary(
    summary: dict[str, Any], files: dict[str, str], console: Console | None = None
) -> None:
    c = console or Console()
    t = Table(title=f"mansoc run: {summary.get('name')}", show_header=False)
    t.add_column("", style="bold")
    t.add_column("")
    t.add_row("status", f"{summary['status']} — {summary['reason']}")
    t.add_row("iterations", f"{summary['iterations']} (conditioning)")
    t.add_row("task error", f"{_fmt(summary['error_initial'])} → {_fmt(summary['error_final'])}")
    t.add_row("rank / epsilon", f"{summary['rank_final']} / {_fmt(summary['epsilon_final'])}")
    t.add_row(
        "wall time", f"{summary['wall_s']:.2f} s (conditioning {summary['conditioning_s']:.2f} s)"
    )
    act = summary.get("actuation")
    if act:
        done = (
            f"turned {act['angle_deg']:.1f}° of {act['target_deg']:g}°"
            if act.get("motion") == "rotate" and act.get("angle_deg") is not None
            else f"{act.get('steps') or 0} steps"
        )
        reps = act.get("replacements") or []
        fingers = ", ".join(r["finger"] for r in reps)
        t.add_row(
            "actuation",
            f"{act.get('motion')}: {done}, {act.get('preemptions') or 0} interrupts, "
            f"{len(reps)} finger replacements" + (f" ({fingers})" if fingers else ""),
        )
    # The state the run ended in: after actuation, its final contacts and fingers.
    final = (act or {}).get("final") or {}
    contacts = (final.get("contacts") or {}).get("contacts") or summary["contacts"]
    fingers = (final.get("fingers") or {}).get("fingers") or summary["fingers"]
    when = " (after actuation)" if final.get("contacts") else ""
    for ct in contacts:
        if ct.get("face") is not None:  # a mesh: no global (u, v), the point says where
            x, y, z = (1000.0 * c for c in ct["position"])
            where = f"at ({x:.1f}, {y:.1f}, {z:.1f}) mm"
        else:
            where = f"u {math.degrees(ct['u']):.2f}°  v {ct['v']:.4f}"
        t.add_row(
            f"contact {ct['name']}",
            where + (f"  ({ct['finger']})" if ct["finger"] else "") + when,
        )
    for f in fingers:
        t.add_row(
            f"finger {f['name']}",
            f"{'reaches' if f['reachable'] else 'does not reach'}  index {f['index']:.3e}",
        )
    c.print(t)
    for k, v in files.items():  # whole paths, never cropped: users copy them
        c.print(f"{k:8s} {v}", soft_wrap=True, highlight=False)


def print_story(story: dict[str, Any], console: Console | None = None) -> None:
    c = console or Console()
    c.print(
        Text.assemble(
            ("run ", "bold"),
            str(story.get("name")),
            "" if story["complete"] else "  (file incomplete: read up to the damage)",
        )
    )
    c.print(f"status {story['status']}: {story['reason']}")
    c.print(
        f"iterations {story['iterations']}, task error {_fmt(story['error_initial'])} → "
        f"{_fmt(story['error_final'])}, rank {story['rank_final']}, "
        f"epsilon {_fmt(story['epsilon_final'])}"
    )
    phases = Table(title="phases")
    for col in ("iteration", "phase", "reason"):
        phases.add_column(col)
    for p in story["phases"]:
        phases.add_row(str(p["iteration"]), p["phase"], p["reason"])
    c.print(phases)
    sw = Table(title="attention switches")
    for col in ("t (s)", "from", "to", "cause", "latency (ms)"):
        sw.add_column(col)
    for s in story["attention_switches"]:
        sw.add_row(
            f"{s['t']:.3f}",
            s["from"] or "(nobody)",
            s["to"] or "(nobody)",
            s["cause"],
            f"{1e3 * s['latency_s']:.3f}",
        )
    c.print(sw)
    final = Table(title="final state")
    for col in ("contact", "finger", "u (deg)", "v", "reaches", "index"):
        final.add_column(col)
    fingers = {f["contact"]: f for f in story["fingers"]}
    for ct in story["contacts"]:
        f = fingers.get(ct["name"])
        final.add_row(
            ct["name"],
            ct["finger"] or "-",
            f"{math.degrees(ct['u']):.2f}",
            f"{ct['v']:.4f}",
            "-" if f is None else ("yes" if f["reachable"] else "no"),
            "-" if f is None else f"{f['index']:.3e}",
        )
    c.print(final)
    for fail in story["failures"]:
        c.print(f"[red]error[/] {fail['source']}: {fail['message']}")
