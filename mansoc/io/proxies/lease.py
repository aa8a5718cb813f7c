"""One owner per proxy: the lease a run holds on the hardware it commands.

A proxy serves one run at a time. A command names its run in the query's attachment
(``{"run": "<id>"}``, :func:`run_attachment`); the first run to command a free proxy takes its
lease, and from then on a command from any other run — or from no run — is answered with an
error naming the owner and is never executed (``status`` is answered for anyone: it changes
nothing). The owner keeps the lease by commanding and by its heartbeat
(``<prefix>/run/<run>/heartbeat``, a few times a second); it gives the lease back with
``{"op": "release"}`` at its end, and loses it when its liveliness token goes or no heartbeat
has come for ``ttl_s``. A command without a run, on a free proxy, runs without taking the lease
(a tool's one-off command, e.g. ``z_get``).

:class:`Lease` is the bookkeeping only: the proxy calls it from zenoh's threads, under its lock.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from typing import Any

__all__ = ["LEASE_TTL_S", "Lease", "run_attachment", "run_of"]

LEASE_TTL_S = 2.0


def run_attachment(run: str) -> bytes:
    """The attachment that names a command's run."""
    return json.dumps({"run": run}).encode()


def run_of(attachment: bytes | None) -> str | None:
    """The run a command's attachment names, or None (no attachment, or not one of ours)."""
    if not attachment:
        return None
    try:
        data = json.loads(attachment)
    except (UnicodeDecodeError, ValueError):
        return None
    run = data.get("run") if isinstance(data, dict) else None
    return run if isinstance(run, str) and 0 < len(run) <= 256 else None


@dataclass
class Lease:
    """Who owns a proxy, since when, and when the owner was last heard from."""

    ttl_s: float = LEASE_TTL_S
    owner: str | None = None
    since: float = 0.0
    heard: float = 0.0
    denied: int = 0
    history: list[tuple[str, str]] = field(default_factory=list)  # (event, run), for the log
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def _expire(self, now: float) -> None:
        if self.owner is not None and now - self.heard > self.ttl_s:
            self.history.append(("expired", self.owner))
            self.owner = None

    def admit(self, run: str | None, now: float | None = None) -> str | None:
        """None if a command of ``run`` may execute (taking or renewing the lease), else the
        error that names the owner."""
        t = time.monotonic() if now is None else now
        with self._lock:
            self._expire(t)
            if self.owner is None:
                if run is not None:
                    self.owner, self.since, self.heard = run, t, t
                    self.history.append(("taken", run))
                return None
            if run == self.owner:
                self.heard = t
                return None
            self.denied += 1
            who = "a command naming no run" if run is None else f"run {run!r}"
            return (
                f"denied: this proxy is owned by run {self.owner!r} (for {t - self.since:.1f} s);"
                f" {who} may not command it"
            )

    def renew(self, run: str, now: float | None = None) -> None:
        """The owner's heartbeat (another run's changes nothing)."""
        t = time.monotonic() if now is None else now
        with self._lock:
            self._expire(t)
            if run == self.owner:
                self.heard = t

    def release(self, run: str, why: str = "released") -> bool:
        """The owner gives the lease back (or its liveliness went): True if it held it."""
        with self._lock:
            if run != self.owner:
                return False
            self.history.append((why, run))
            self.owner = None
            return True

    def state(self, now: float | None = None) -> dict[str, Any]:
        """The lease for the proxy's state stream."""
        t = time.monotonic() if now is None else now
        with self._lock:
            self._expire(t)
            return {"owner": self.owner, "denied": self.denied}

    def events(self) -> list[tuple[str, str]]:
        """The lease's events since the last call (taken, released, expired, gone)."""
        with self._lock:
            out, self.history = self.history, []
            return out
