"""The proxy process skeleton shared by the arm and the hand.

A proxy is its own OS process with one zenoh session. It declares a liveliness token
``hw/<device>/alive``, a queryable ``hw/<device>/cmd`` and publishes ``hw/<device>/state`` at a
fixed rate with an application heartbeat (a sequence number and the proxy's clock), because a
live token alone does not prove a healthy process.

Every command is validated on arrival, in the queryable's handler: a bad one (not JSON, not an
object, unknown op, wrong types, non-finite numbers, out of limits, too large) gets an error
reply naming the problem and is never executed; the proxy counts it in its state and carries
on — it never dies of input. Valid commands go to one worker thread and are executed in order;
the reply is sent when the command has finished.

A proxy serves one run at a time (:mod:`mansoc.io.proxies.lease`): a command from a run other
than the lease's owner is answered with an error naming the owner, counted as ``denied`` and
never executed. ``{"op": "lease"}`` takes (or renews) the lease explicitly, ``{"op":
"release"}`` gives it back; the owner's heartbeat renews it and its liveliness token going
releases it. Lease events and the denials are written to the proxy's log.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import sys
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import zenoh

from mansoc.io.bus import JSON, BusConfig, BusError, Keys, direct, encode, open_session
from mansoc.io.proxies.commands import CommandError
from mansoc.io.proxies.lease import Lease, run_of

__all__ = ["CommandError", "Proxy", "require"]

MAX_COMMAND_BYTES = 16 * 1024 * 1024  # a mesh object of MAX_MESH_FACES faces, as JSON, fits


def require(cond: bool, message: str) -> None:
    if not cond:
        raise CommandError(message)


class Proxy(ABC):
    """A hardware proxy: validate, execute in order, publish state."""

    device: str = "device"

    def __init__(self, config: BusConfig, rate_hz: float = 50.0) -> None:
        self.config = config
        self.keys = Keys(config.prefix)
        self.rate_hz = rate_hz
        self.received = 0
        self.rejected = 0
        self.executed = 0
        self.failed = 0
        self.busy = False
        self.last_error: str | None = None
        self._seq = 0
        self._t0 = time.monotonic()
        self._work: queue.Queue[tuple[zenoh.Query, dict[str, Any]] | None] = queue.Queue()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._side: zenoh.Session | None = None  # the subscriptions' own, when it connects
        self.lease = Lease()
        self._denied_logged = 0
        self._listening: list[Any] = []

    # -- to implement ---------------------------------------------------------------------------
    @abstractmethod
    def validate(self, command: dict[str, Any]) -> dict[str, Any]:
        """Check a command completely; return its normalised form or raise CommandError."""

    @abstractmethod
    def execute(self, command: dict[str, Any]) -> dict[str, Any]:
        """Carry out a validated command (may take time); return the reply's fields."""

    @abstractmethod
    def sensed(self) -> dict[str, Any]:
        """The device's sensed state."""

    def start_device(self) -> None:  # noqa: B027 - optional hook
        """Start device threads (controllers); called once before serving."""

    def stop_device(self) -> None:  # noqa: B027 - optional hook
        """Stop device threads."""

    def subscriptions(self) -> dict[str, Callable[[zenoh.Sample], None]]:
        """Key expressions the proxy listens to besides its commands (another device's state),
        each with its callback (on zenoh's thread)."""
        return {}

    # -- serving --------------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        with self._lock:
            self._seq += 1
            counts = {
                "received": self.received,
                "rejected": self.rejected,
                "executed": self.executed,
                "failed": self.failed,
            }
            busy, last_error = self.busy, self.last_error
        return {
            "device": self.device,
            "seq": self._seq,
            "t": time.monotonic() - self._t0,
            "busy": busy,
            "last_error": last_error,
            **counts,
            **self.lease.state(),
            **self.sensed(),
        }

    def encode_state(self, state: dict[str, Any]) -> bytes:
        """A state sample as the bus carries it (strict JSON)."""
        return encode(state)

    def _reply(self, query: zenoh.Query, payload: dict[str, Any]) -> None:
        try:
            query.reply(query.key_expr, encode(payload), encoding=JSON)
        except zenoh.ZError:
            pass  # the asker went away; nothing to do
        finally:
            query.drop()

    @staticmethod
    def parse(raw: bytes) -> dict[str, Any]:
        """A command's bytes as a JSON object with a string ``op`` (CommandError if not); its
        fields are :meth:`validate`'s to check."""
        require(len(raw) > 0, "empty command: send a JSON object")
        require(len(raw) <= MAX_COMMAND_BYTES, f"command larger than {MAX_COMMAND_BYTES} bytes")
        try:
            data = json.loads(raw)
        except (UnicodeDecodeError, ValueError) as exc:
            raise CommandError(f"not JSON: {exc}") from None
        require(isinstance(data, dict), "a command is a JSON object")
        require(isinstance(data.get("op"), str), "command has no 'op'")
        return dict(data)

    def _on_query(self, query: zenoh.Query) -> None:
        with self._lock:
            self.received += 1
        try:
            data = self.parse(query.payload.to_bytes() if query.payload is not None else b"")
            op = data["op"]
            attachment = query.attachment
            run = run_of(None if attachment is None else attachment.to_bytes())
            if op != "status":
                denial = self.lease.admit(run)
                if denial is not None:
                    with self._lock:
                        self.last_error = denial
                    self._reply(query, {"ok": False, "op": op, "error": denial})
                    return
            if op in ("lease", "release"):
                self._lease_op(query, op, run)
                return
            command = self.validate(data)
        except CommandError as exc:
            with self._lock:
                self.rejected += 1
                self.last_error = str(exc)
            self._reply(query, {"ok": False, "error": str(exc)})
            return
        except Exception as exc:  # a validator bug must not kill the proxy either
            with self._lock:
                self.rejected += 1
                self.last_error = f"internal error: {exc}"
            self._reply(query, {"ok": False, "error": f"internal error: {exc}"})
            return
        if command.get("op") == "status":
            self._reply(query, {"ok": True, "op": "status", "state": self.state()})
            return
        self._work.put((query, command))

    def _lease_op(self, query: zenoh.Query, op: str, run: str | None) -> None:
        """``lease`` (admitted above: the lease is ``run``'s now, or it named no run) and
        ``release``."""
        if op == "release" and run is not None:
            self.lease.release(run)
        self._reply(query, {"ok": True, "op": op, "owner": self.lease.state()["owner"]})

    def _lease_watch(self, session: zenoh.Session) -> list[Any]:
        """The runs' heartbeats renew the lease; the owner's liveliness token going ends it."""
        heartbeat = self.keys.run("*", "heartbeat")
        alive = self.keys.run("*", "alive")

        def on_heartbeat(sample: zenoh.Sample) -> None:
            self.lease.renew(str(sample.key_expr).split("/")[-2])

        def on_alive(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.DELETE:
                self.lease.release(str(sample.key_expr).split("/")[-2], "gone")

        return [
            session.declare_subscriber(heartbeat, direct(on_heartbeat)),
            session.liveliness().declare_subscriber(alive, direct(on_alive)),
        ]

    def _log_lease(self) -> None:
        """The lease's events and new denials, on the proxy's log."""
        for event, run in self.lease.events():
            self._say(
                f"lease {event} by run {run!r}"
                if event == "taken"
                else f"lease of run {run!r} {event}"
            )
        denied = self.lease.denied
        if denied != self._denied_logged:
            self._say(
                f"{denied - self._denied_logged} commands denied (not the owner's; {denied} in all)"
            )
            self._denied_logged = denied

    def _say(self, text: str) -> None:
        print(f"mansoc proxy {self.device}: {text}", file=sys.stderr, flush=True)

    def _worker(self) -> None:
        while True:
            item = self._work.get()
            if item is None:
                return
            query, command = item
            if self._stop.is_set():  # queued before the stop: refused, not started
                self._reply(query, {"ok": False, "op": command["op"], "error": "proxy stopping"})
                continue
            with self._lock:
                self.busy = True
            try:
                result = self.execute(command)
                reply = {"ok": True, "op": command["op"], **result}
                with self._lock:
                    self.executed += 1
            except CommandError as exc:
                reply = {"ok": False, "op": command["op"], "error": str(exc)}
                with self._lock:
                    self.failed += 1
                    self.last_error = str(exc)
            except Exception as exc:
                reply = {"ok": False, "op": command["op"], "error": f"internal error: {exc}"}
                with self._lock:
                    self.failed += 1
                    self.last_error = reply["error"]
            finally:
                with self._lock:
                    self.busy = False
            self._reply(query, reply)

    def _publisher(self, session: zenoh.Session) -> None:
        pub = session.declare_publisher(self.keys.hw(self.device, "state"), encoding=JSON)
        period = 1.0 / self.rate_hz
        next_t = time.monotonic()
        try:
            while not self._stop.is_set():
                pub.put(self.encode_state(self.state()))
                next_t += period
                self._stop.wait(max(0.0, next_t - time.monotonic()))
        finally:
            pub.undeclare()

    def _listen(self, subscriptions: dict[str, Callable[[zenoh.Sample], None]]) -> None:
        """The subscriptions, on a client session of their own: what another device publishes
        reaches this one through the session it connected to only as a client's (a zenoh peer
        forwards to its clients, not to other peers). A client opens only once its endpoint
        listens, so it is tried until then."""
        config = replace(self.config, listen=(), mode="client")
        while not self._stop.is_set():
            try:
                session = open_session(config)
            except BusError:
                self._stop.wait(0.5)
                continue
            self._side = session
            self._listening = [
                session.declare_subscriber(k, direct(cb)) for k, cb in subscriptions.items()
            ]
            return

    def serve(self, *, parent_pid: int | None = None) -> int:
        """Run until SIGTERM or SIGINT (or the parent's death); returns the exit code.

        ``parent_pid``: the process that started this proxy. An embedded proxy never outlives
        the runtime that started it, even one killed with SIGKILL — and even killed while the
        proxy was still starting up (then the proxy is already an orphan here and stops at once).
        """
        if parent_pid is not None and os.getppid() != parent_pid:
            return 0
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: self._stop.set())
        session = open_session(self.config)
        subscriptions = self.subscriptions()
        listener: threading.Thread | None = None
        try:
            if subscriptions and self.config.connect:
                listener = threading.Thread(
                    target=self._listen, args=(subscriptions,), name="listen", daemon=True
                )
                listener.start()
            self.start_device()
            worker = threading.Thread(
                target=self._worker, name=f"{self.device}-worker", daemon=True
            )
            worker.start()
            queryable = session.declare_queryable(
                self.keys.hw(self.device, "cmd"), direct(self._on_query)
            )
            if listener is None:
                self._listening = [
                    session.declare_subscriber(k, direct(cb)) for k, cb in subscriptions.items()
                ]
            watching = self._lease_watch(session)
            token = session.liveliness().declare_token(self.keys.hw(self.device, "alive"))
            publisher = threading.Thread(
                target=self._publisher, args=(session,), name=f"{self.device}-state", daemon=True
            )
            publisher.start()
            where = ", ".join(self.config.endpoints)
            secure = self.config.secure
            who = f" as {secure.identity.name} (mutual TLS)" if secure is not None else ""
            self._say(f"serving {self.keys.hw(self.device, 'cmd')} on {where}{who}; Ctrl-C stops")
            while not self._stop.wait(0.2):
                self._log_lease()
                if parent_pid is not None and os.getppid() != parent_pid:
                    self._stop.set()  # the state publisher stops now too
                    break
            token.undeclare()
            for entity in watching:
                entity.undeclare()
            queryable.undeclare()
            for subscriber in self._listening:
                subscriber.undeclare()
            self._listening = []
            self._work.put(None)
            publisher.join(timeout=2)
            worker.join(timeout=0.5)  # a motion under way is abandoned (a daemon thread)
        finally:
            self._stop.set()
            if listener is not None:
                listener.join(timeout=2)
            self.stop_device()
            if self._side is not None:
                self._side.close()
            session.close()
        self._log_lease()
        self._say(
            f"stopped ({self.executed} commands executed, {self.rejected} rejected,"
            f" {self.lease.denied} denied)"
        )
        return 0
