"""A busy bus on purpose: monitors subscribed to the runs and a client flooding the command keys
with garbage — what a run must withstand (tests/io/test_bus_load.py, ``make bench``).

:class:`BusLoad` opens ``monitors`` client sessions, each subscribed to ``<prefix>/run/**`` (one
counts every sample in a Python callback, as a monitor handles each; the others take theirs off
the wire into a ring buffer, so that twenty monitors do not cost this machine twenty Python
consumers), and
one more that sends ``rate_hz`` queries a second to the hardware's command keys, round-robin,
each payload from :data:`GARBAGE`: not JSON, not an object, no op, unknown ops, wrong types,
non-finite numbers, out-of-range postures, bad VAL II. None of them is a command a proxy may
execute, so a proxy that executed one is at fault. The flood is paced in 10 ms bursts from its
own thread, and counts what it sent and what came back (refusals; an ``ok`` reply would be a
garbage command executed). Replies go to a FIFO channel per query, read once the query has
ended: a Python callback per query would cost ten times the query and cap the flood near
4,000 queries a second.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import zenoh

from mansoc.io.bus import JSON, BusConfig, BusError, Keys, open_session

__all__ = ["GARBAGE", "BusLoad", "LoadCounts"]

GARBAGE: tuple[bytes, ...] = (
    b"\xff\xfe not utf-8",
    b"{",
    b"[]",
    b'"open"',
    b"{}",
    b'{"op": 7}',
    b'{"op": "self-destruct"}',
    b'{"op": "move"}',
    b'{"op": "move", "val": "MOVE nowhere"}',
    b'{"op": "move", "val": "SET a = TRANS(NaN, 0, 0, 0, 0, 0)\\nMOVE a"}',
    b'{"op": "preshape", "postures": {"index": [9, 9, 9, 9]}}',
    b'{"op": "preshape", "postures": {"sixth": [0, 0, 0, 0]}}',
    b'{"op": "grasp", "fingers": "all"}',
    b'{"op": "object", "shape": "cylinder", "radius": -1}',
    b'{"op": "open", "extra": 1e999}',
)

_BURST_S = 0.01
_QUERY_S = 0.5  # each garbage query's timeout


@dataclass
class LoadCounts:
    """What the load did: samples the monitors received, queries sent and replies back."""

    samples: int = 0  # what the counting monitor received
    monitors_fed: int = 0  # how many monitors received anything
    sent: int = 0
    refused: int = 0
    accepted: int = 0  # an ``ok`` reply to garbage: a proxy executed it (or answered it as valid)
    seconds: float = 0.0

    @property
    def rate_hz(self) -> float:
        return self.sent / self.seconds if self.seconds > 0 else 0.0


def _fed(ring: Any) -> bool:
    try:
        return ring.try_recv() is not None
    except zenoh.ZError:
        return False


@dataclass
class BusLoad:
    """Monitors and a flood on the run at ``endpoint`` (see the module doc)."""

    endpoint: str
    monitors: int = 20
    rate_hz: float = 10_000.0
    devices: tuple[str, ...] = ("arm", "hand")
    prefix: str = "mansoc"
    counts: LoadCounts = field(default_factory=LoadCounts)
    _sessions: list[Any] = field(default_factory=list)
    _declared: list[Any] = field(default_factory=list)
    _rings: list[Any] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _thread: threading.Thread | None = None

    def _open(self, timeout: float) -> zenoh.Session:
        config = BusConfig(connect=(self.endpoint,), mode="client", prefix=self.prefix)
        deadline = time.monotonic() + timeout
        while True:
            try:
                session = open_session(config)
            except BusError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
                continue
            self._sessions.append(session)
            return session

    def start(self, timeout: float = 30.0) -> None:
        """Connect (retrying until the endpoint listens, up to ``timeout``) and start."""
        keys = Keys(self.prefix)
        for n in range(self.monitors):
            session = self._open(timeout)
            if n == 0:  # one monitor counts every sample, in Python, as a monitor does
                self._declared.append(session.declare_subscriber(keys.run("**"), self._on_sample))
            else:  # the others take every sample off the wire, into a ring nobody reads
                ring = session.declare_subscriber(keys.run("**"), zenoh.handlers.RingChannel(16))
                self._declared.append(ring)
                self._rings.append(ring)
        flood = self._open(timeout)
        self._thread = threading.Thread(
            target=self._flood, args=(flood,), name="flood", daemon=True
        )
        self._thread.start()

    def _on_sample(self, _sample: zenoh.Sample) -> None:
        with self._lock:
            self.counts.samples += 1

    def _count(self, replies: Any) -> None:
        """The replies of a finished query (a FIFO channel: a callback per query costs a zenoh
        thread hand-over each, ten times the query itself)."""
        refused = accepted = 0
        while True:
            try:
                reply = replies.try_recv()
            except zenoh.ZError:  # empty and closed: the query has ended
                break
            if reply is None:
                break
            ok = reply.ok
            if ok is not None and ok.payload.to_bytes().startswith(b'{"ok":true'):
                accepted += 1
            else:
                refused += 1
        with self._lock:
            self.counts.refused += refused
            self.counts.accepted += accepted

    def _flood(self, session: zenoh.Session) -> None:
        keys = [Keys(self.prefix).hw(d, "cmd") for d in self.devices]
        per_burst = round(self.rate_hz * _BURST_S)
        pending: deque[tuple[float, Any]] = deque()
        n = 0
        t0 = next_t = time.monotonic()
        while not self._stop.is_set():
            for _ in range(per_burst):
                try:
                    replies = session.get(
                        keys[n % len(keys)],
                        zenoh.handlers.FifoChannel(4),
                        payload=GARBAGE[n % len(GARBAGE)],
                        encoding=JSON,
                        timeout=_QUERY_S,
                    )
                    pending.append((time.monotonic(), replies))
                except zenoh.ZError:
                    pass
                n += 1
            now = time.monotonic()
            while pending and now - pending[0][0] > _QUERY_S + 0.1:
                self._count(pending.popleft()[1])
            with self._lock:
                self.counts.sent = n
                self.counts.seconds = now - t0
            next_t += _BURST_S
            self._stop.wait(max(0.0, next_t - time.monotonic()))
        time.sleep(_QUERY_S + 0.1)  # the last queries end
        while pending:
            self._count(pending.popleft()[1])

    def stop(self) -> LoadCounts:
        """Stop the flood, close every session; the counts."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=_QUERY_S + 5)
        with self._lock:
            self.counts.monitors_fed = (
                1 + sum(_fed(r) for r in self._rings) if self._declared else 0
            )
        for entity in self._declared:
            entity.undeclare()
        for session in self._sessions:
            session.close()
        self._declared.clear()
        self._sessions.clear()
        with self._lock:
            return LoadCounts(**self.counts.__dict__)


def main(argv: list[str] | None = None) -> int:
    """``python -m mansoc.io.load ENDPOINT [--monitors N] [--rate HZ]``: the load until stdin
    closes (or SIGTERM), then its counts as one JSON line on stdout."""
    import argparse
    import json
    import signal
    import sys

    p = argparse.ArgumentParser(prog="python -m mansoc.io.load")
    p.add_argument("endpoint")
    p.add_argument("--monitors", type=int, default=20)
    p.add_argument("--rate", type=float, default=10_000.0)
    p.add_argument("--prefix", default="mansoc")
    args = p.parse_args(argv)
    load = BusLoad(args.endpoint, monitors=args.monitors, rate_hz=args.rate, prefix=args.prefix)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())

    def until_stdin_closes() -> None:
        sys.stdin.read()
        done.set()

    threading.Thread(target=until_stdin_closes, daemon=True).start()
    load.start(timeout=60)
    print("started", file=sys.stderr, flush=True)
    done.wait()
    counts = load.stop()
    print(json.dumps({**counts.__dict__, "rate_hz": counts.rate_hz}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
