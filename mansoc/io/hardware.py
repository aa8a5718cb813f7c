"""The runtime's side of the hardware: proxy processes, their health, and the command queue.

:func:`spawn_proxies` starts ``mansoc proxy arm`` and ``mansoc proxy hand`` as child processes
connected to the runtime's loopback endpoint (``hardware: embedded``); with ``external`` the
runtime only looks for proxies someone else started. :class:`HardwareLink` waits for their
liveliness tokens, copies their state streams to the journal (MCAP ``/hw/<device>/state``) and
the blackboard, and watches two signs of life: the token, and an application heartbeat (the
state's sequence number must keep arriving). Either failing calls ``on_lost`` once per device.

:class:`CommandQueue` is the paper's child process: it submits arm and hand subtasks over the bus
and awaits their replies asynchronously while planning goes on; every command and reply goes to
the journal (``/hw/<device>/cmd``, ``/hw/<device>/reply``). After ``halt`` it sends nothing more
and fails whatever is still waiting.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mansoc.errors import MansocError
from mansoc.io.bus import AsyncBus, BusError
from mansoc.io.journal import Journal
from mansoc.io.proxies.lease import run_attachment

__all__ = [
    "DEVICES",
    "CommandQueue",
    "HardwareAborted",
    "HardwareLink",
    "spawn_proxies",
    "stop_processes",
]

DEVICES = ("arm", "hand")


class HardwareAborted(MansocError):
    """A command could not be carried out because the hardware link was halted."""


def spawn_proxies(
    endpoint: str,
    prefix: str,
    log_dir: Path,
    devices: Sequence[str] = DEVICES,
    *,
    args: Mapping[str, Sequence[str]] | None = None,
    secure: Path | None = None,
) -> list[subprocess.Popen[bytes]]:
    """Start one proxy process per device, connected to ``endpoint``, each with its own
    options from ``args`` (e.g. the hand's ``--sim mujoco``); with ``secure`` (a keys
    directory), each as its role's identity.

    Each proxy's output goes to ``log_dir/proxy-<device>.log`` (a pipe nobody reads could fill
    up and stall the proxy).
    """
    procs = []
    for device in devices:
        extra = list((args or {}).get(device, ()))
        if secure is not None:
            extra += ["--secure", str(secure.resolve())]
        with (log_dir / f"proxy-{device}.log").open("wb") as log:
            procs.append(
                subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "mansoc.cli",
                        "proxy",
                        device,
                        "--connect",
                        endpoint,
                        "--prefix",
                        prefix,
                        "--parent-pid",
                        str(os.getpid()),
                        *extra,
                    ],
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                )
            )
    return procs


def stop_processes(procs: Sequence[subprocess.Popen[bytes]], timeout: float = 3.0) -> None:
    """SIGTERM, wait, then SIGKILL what is left; reap everything."""
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout
    for p in procs:
        try:
            p.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.kill(p.pid, signal.SIGKILL)
            p.wait()


@dataclass
class HardwareLink:
    """Liveliness, heartbeat and state of the proxies."""

    bus: AsyncBus
    journal: Journal
    on_lost: Callable[[str, str], None]
    on_state: Callable[[str, dict[str, Any]], None] | None = None
    devices: tuple[str, ...] = DEVICES
    heartbeat_timeout: float = 0.5
    alive: dict[str, bool] = field(default_factory=dict)
    last_state: dict[str, float] = field(default_factory=dict)
    states: dict[str, dict[str, Any]] = field(default_factory=dict)
    lost: dict[str, str] = field(default_factory=dict)
    _appeared: asyncio.Event = field(default_factory=asyncio.Event)
    _closing: bool = False

    def start(self) -> None:
        keys = self.bus.keys
        for device in self.devices:
            self.bus.watch_liveliness(keys.hw(device, "alive"), self._liveliness)
            self.bus.subscribe_raw(keys.hw(device, "state"), self._state)

    def _device_of(self, key: str) -> str:
        return key.split("/")[-2]

    def _liveliness(self, key: str, alive: bool) -> None:
        device = self._device_of(key)
        was = self.alive.get(device, False)
        self.alive[device] = alive
        if alive:
            self.journal.log("info", f"hw/{device}", f"{device} proxy alive")
        elif self._closing:  # the run stops its proxies: expected
            self.journal.log("info", f"hw/{device}", f"{device} proxy stopped (the run is over)")
        else:
            self.journal.log("error", f"hw/{device}", f"{device} proxy lost its liveliness token")
        if alive and all(self.alive.get(d) for d in self.devices):
            self._appeared.set()
        if was and not alive:
            self._lose(device, "liveliness token lost")

    def _state(self, key: str, payload: Any, raw: bytes) -> None:
        device = self._device_of(key)
        if not isinstance(payload, dict):
            return
        self.last_state[device] = time.monotonic()
        self.states[device] = payload
        self.journal.hardware(device, "state", payload, raw)
        if self.on_state is not None:
            self.on_state(device, payload)

    def closing(self) -> None:
        """The run is over: proxies going away from now on are expected, not faults."""
        self._closing = True

    def _lose(self, device: str, cause: str) -> None:
        if device in self.lost or self._closing:
            return
        self.lost[device] = cause
        self.on_lost(device, cause)

    async def wait_alive(self, timeout: float) -> None:
        """Until every proxy's token is up and its state is flowing; BusError on timeout."""
        deadline = time.monotonic() + timeout
        try:
            await asyncio.wait_for(self._appeared.wait(), timeout)
            while not all(d in self.last_state for d in self.devices):
                if time.monotonic() > deadline:
                    raise TimeoutError
                await asyncio.sleep(0.01)
        except TimeoutError:
            missing = [d for d in self.devices if not self.alive.get(d) or d not in self.last_state]
            raise BusError(
                f"no hardware proxy answered for {', '.join(missing)} within {timeout:g} s"
            ) from None

    async def watchdog(self) -> None:
        """Declare a device lost when its state stream stops (a helper task of the run)."""
        while True:
            await asyncio.sleep(self.heartbeat_timeout / 5)
            now = time.monotonic()
            for device in self.devices:
                seen = self.last_state.get(device)
                if seen is not None and now - seen > self.heartbeat_timeout:
                    self._lose(device, f"heartbeat stale for {now - seen:.2f} s")


@dataclass
class CommandQueue:
    """Submits subtasks to the proxies and awaits their completion asynchronously."""

    bus: AsyncBus
    journal: Journal
    run_id: str | None = None  # named in every command: the proxies' lease (lease.py)
    timeout: float = 30.0
    loss_grace_s: float = 2.0  # an unanswered command waits this long for news of a lost device
    halted: str | None = None
    sent: int = 0
    _halt: asyncio.Event = field(default_factory=asyncio.Event)

    @property
    def attachment(self) -> bytes | None:
        """What names this queue's run in each command (None: no run)."""
        return None if self.run_id is None else run_attachment(self.run_id)

    def halt(self, reason: str) -> None:
        if self.halted is None:
            self.halted = reason
            self._halt.set()

    async def submit(
        self, device: str, command: dict[str, Any], timeout: float | None = None
    ) -> dict[str, Any]:
        """Send ``command`` to ``device`` and wait for its reply (or the halt)."""
        if self.halted is not None:
            raise HardwareAborted(f"not sent to {device}: {self.halted}")
        self.sent += 1
        self.journal.hardware(device, "cmd", command)
        request = asyncio.ensure_future(
            self.bus.request(
                self.bus.keys.hw(device, "cmd"), command, timeout or self.timeout, self.attachment
            )
        )
        halt = asyncio.ensure_future(self._halt.wait())
        done, _ = await asyncio.wait({request, halt}, return_when=asyncio.FIRST_COMPLETED)
        if request not in done:
            request.add_done_callback(lambda f: f.exception() if not f.cancelled() else None)
            raise HardwareAborted(f"{device} command abandoned: {self.halted}")
        halt.cancel()
        try:
            reply = request.result()
        except BusError as exc:
            # A proxy killed mid-command ends its query unanswered a moment before its token
            # goes: that is the device lost (an abort), not the device refusing the command.
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._halt.wait(), self.loss_grace_s)
            if self.halted is not None:
                raise HardwareAborted(f"{device} command abandoned: {self.halted}") from None
            reply = {"ok": False, "error": str(exc)}
        self.journal.hardware(device, "reply", reply)
        return reply
