"""A run on the bus: its topics published live, its latest state for whoever joins late.

:class:`RunPublisher` owns what a run (or a replay) declares on the bus: the liveliness token
``<prefix>/run/<run>/alive``, one publisher per key under ``<prefix>/run/<run>/...``, and a
queryable on ``<prefix>/run/<run>/**`` that answers with the latest payload of every key the
query names. A monitor that joins mid-run subscribes first, then queries, and so shows the run's
current iteration, agents and attention at once instead of waiting for them to change; plain
zenoh tools get the same with a get on ``mansoc/run/**``.

As a journal subscriber (``journal.subscribe(publisher, blackboard=False)`` and
``journal.subscribe_encoded(publisher.encoded)``) it puts every blackboard write (the bytes the
MCAP gets, encoded once), agent status, attention switch, log line and the summary on the bus.
Hardware topics are not echoed: they are on the bus already, under ``<prefix>/hw/<device>/...``.

Writes come from the event loop's thread (or a replay's), answers from zenoh's threads: the
latest payloads are kept encoded, under a lock. The puts themselves are made by a thread of the
publisher's own, in the order written: a put costs its caller the fan-out to every subscribed
session (some 25 µs with twenty monitors, with the GIL released), which the control loop need
not wait for. :meth:`RunPublisher.close` sends what is queued before it undeclares.

A key nobody subscribes to is not put at all: each key's publisher keeps its matching status
(zenoh's matching listener), and a write to an unmatched key only becomes its latest. Zenoh
routes a put only to the subscribers it has heard of, so a monitor loses nothing by this that
it would have got; and a 1 kHz loop's five writes a step cost the sender thread and the GIL
nothing while no one watches.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from typing import Any

import zenoh

from mansoc.io.bus import JSON, Keys, direct, encode

__all__ = ["RunPublisher"]


class RunPublisher:
    """A run's keys on the bus, with the latest of each answered to queries."""

    def __init__(self, session: zenoh.Session, keys: Keys, run_id: str) -> None:
        self.session = session
        self.keys = keys
        self.run_id = run_id
        self.published = 0  # writes taken
        self.sent = 0  # puts made (a key nobody subscribes to is not put)
        self._latest: dict[str, bytes] = {}
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._matching: dict[str, bool] = {}  # key → whether a subscriber matches it
        self._listeners: list[Any] = []
        self._lock = threading.Lock()
        self._closed = False
        self._outbox: queue.SimpleQueue[tuple[zenoh.Publisher, bytes] | None] = queue.SimpleQueue()
        self._sender = threading.Thread(target=self._send, name="run-publisher", daemon=True)
        self._sender.start()
        # A key every run publishes (its summary), declared up front: whether anyone listens.
        self._probe = self._declare(keys.summary(run_id))
        self._queryable = session.declare_queryable(keys.run(run_id, "**"), direct(self._answer))
        self._token = session.liveliness().declare_token(keys.run_alive(run_id))

    def key(self, topic: str) -> str:
        """The bus key of a journal topic: ``/bb/contacts`` → ``<prefix>/run/<run>/bb/contacts``."""
        return self.keys.run(self.run_id, *topic.strip("/").split("/"))

    def __call__(self, topic: str, payload: dict[str, Any]) -> None:
        """A journal event: put on the bus (hardware topics excepted, see the module doc)."""
        if not topic.startswith("/hw/"):
            self.put(self.key(topic), payload)

    def encoded(self, topic: str, data: bytes) -> None:
        """A journal event already encoded (a blackboard write, as recorded): put on the bus."""
        self.put_encoded(self.key(topic), data)

    def put(self, key: str, payload: Any) -> None:
        """Publish ``payload`` (JSON) on ``key`` and keep it as that key's latest."""
        self.put_encoded(key, encode(payload))

    def put_encoded(self, key: str, data: bytes) -> None:
        """:meth:`put` of a payload already encoded (UTF-8 JSON)."""
        with self._lock:
            if self._closed:
                return
            self._latest[key] = data
            pub = self._publishers.get(key)
            if pub is None:
                pub = self._declare(key)
            if self._matching[key]:
                self._outbox.put((pub, data))
        self.published += 1

    def _declare(self, key: str) -> zenoh.Publisher:
        """``key``'s publisher, its matching status kept from now on (under the lock)."""
        pub = self.session.declare_publisher(key, encoding=JSON)
        self._publishers[key] = pub
        matching = self._matching

        def changed(status: zenoh.MatchingStatus, key: str = key) -> None:
            matching[key] = bool(status.matching)

        self._listeners.append(pub.declare_matching_listener(direct(changed)))
        matching[key] = _matches(pub)
        return pub

    def _send(self) -> None:
        while (item := self._outbox.get()) is not None:
            pub, data = item
            with contextlib.suppress(zenoh.ZError):
                pub.put(data)
            self.sent += 1

    def subscribed(self) -> bool:
        """Whether any subscriber matches the run's keys (its summary's key stands for all)."""
        return _matches(self._probe)

    def wait_for_subscriber(self, timeout: float) -> bool:
        """Wait up to ``timeout`` seconds for a subscriber; whether one came."""
        deadline = time.monotonic() + timeout
        while not self.subscribed():
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.02)
        return True

    def _answer(self, query: zenoh.Query) -> None:
        wanted = query.key_expr
        with self._lock:
            latest = list(self._latest.items())
        for key, data in latest:
            if zenoh.KeyExpr(key).intersects(wanted):
                with contextlib.suppress(zenoh.ZError):
                    query.reply(key, data, encoding=JSON)

    def close(self) -> None:
        """Undeclare the token, the queryable and the publishers (the session stays open)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            publishers = list(self._publishers.values())
            self._publishers.clear()
        self._outbox.put(None)  # what was written before is sent first
        self._sender.join(timeout=5)
        entities: list[Any] = [self._token, self._queryable, *self._listeners, *publishers]
        for entity in entities:
            with contextlib.suppress(Exception):
                entity.undeclare()


def _matches(pub: zenoh.Publisher) -> bool:
    """Whether a subscriber matches ``pub``'s key now."""
    with contextlib.suppress(zenoh.ZError):
        # A MatchingStatus at run time, whatever the stubs say (they type it bool).
        status: Any = pub.matching_status
        return bool(getattr(status, "matching", status))
    return False
