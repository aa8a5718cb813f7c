"""The hardware session of a run: the bus, the proxies, their link and the command queue.

:meth:`HardwareSession.open` starts the link to the proxies over the run's bus (spawning them
on its endpoint when ``embedded``) and waits until both are alive. Sensed states become
``hw_arm``/``hw_hand`` blackboard writes; a proxy lost mid-run halts the command queue and
reports the fault to the run's :class:`~mansoc.society.agents.phases.PhaseAgent`. The session
executes the conditioned grasp for that agent (:meth:`HardwareSession.executor`) and, with
``execution.states: intermediate``, sends every planned hand frame to the arm as it is written.
"""

from __future__ import annotations

import asyncio
import contextlib
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mansoc.domain.geometry import Transform
from mansoc.experiment.loading import Experiment, gravity, placement
from mansoc.io.bus import JSON, AsyncBus, BusError, encode
from mansoc.io.execution import execute_grasp, val_for_hand_frame
from mansoc.io.hardware import (
    CommandQueue,
    HardwareAborted,
    HardwareLink,
    spawn_proxies,
    stop_processes,
)
from mansoc.io.journal import Journal
from mansoc.io.proxies.lease import LEASE_TTL_S
from mansoc.io.sensed import SensedObject
from mansoc.society.agents.conditioning import ConditioningAgent, ConditioningOutcome
from mansoc.society.agents.context import ConditioningMemo
from mansoc.society.agents.phases import Executor, PhaseAgent
from mansoc.society.blackboard import Blackboard
from mansoc.society.state import HAND_FRAME, SensedState

__all__ = ["HardwareSession"]

_CORE = ("device", "seq", "t", "busy", "rejected", "executed")


@dataclass
class HardwareSession:
    """One run's connection to its proxies (see the module doc)."""

    mode: str
    endpoints: list[str]
    bus: AsyncBus
    link: HardwareLink
    queue: CommandQueue
    procs: list[subprocess.Popen[bytes]]
    execution: dict[str, Any] | None = None
    proxy_status: dict[str, dict[str, Any]] = field(default_factory=dict)
    sensed: SensedObject | None = None  # a simulated hand's account of the object
    finished: bool = False
    executing: bool = False  # the grasp is being executed: the planning's hand frames are done
    proxy_args: dict[str, list[str]] = field(default_factory=dict)  # embedded: how each started
    leased: bool = False  # the proxies' leases are this run's

    @classmethod
    async def open(
        cls,
        mode: str,
        bus: AsyncBus,
        endpoints: list[str],
        *,
        journal: Journal,
        board: Blackboard,
        phases: PhaseAgent,
        out: Path,
        wait_s: float,
        proxy_args: Mapping[str, tuple[str, ...]] | None = None,
        sensed: SensedObject | None = None,
        run_id: str | None = None,
        secure: Path | None = None,
    ) -> HardwareSession:
        """Start the link on ``bus``, spawn the proxies (``embedded``, connecting to the first of
        the bus's ``endpoints``; as their roles' identities with ``secure``), wait for them and
        take their leases for ``run_id``; a proxy that never comes up, or that another run
        owns, refuses the run (``phases.refuse``), with the reason logged."""
        queue = CommandQueue(bus, journal, run_id=run_id)
        hw_view = board.view("hardware", writes={"hw_arm", "hw_hand"})
        session: list[HardwareSession] = []

        def on_state(device: str, payload: dict[str, Any]) -> None:
            if device == "hand" and sensed is not None:
                sensed.update(payload)
            hw_view.write(
                f"hw_{device}",
                SensedState(
                    device=device,
                    seq=int(payload.get("seq", 0)),
                    t=float(payload.get("t", 0.0)),
                    busy=bool(payload.get("busy")),
                    rejected=int(payload.get("rejected", 0)),
                    executed=int(payload.get("executed", 0)),
                    data={k: v for k, v in payload.items() if k not in _CORE},
                ),
            )

        def on_lost(device: str, cause: str) -> None:
            if session and session[0].finished:
                return  # the run is over: proxies stopping now are not a fault
            reason = f"{device} proxy lost ({cause})"
            if phases.stopped is None:
                journal.log("error", f"hw/{device}", reason)
                queue.halt(reason)
                phases.fault(reason)

        link = HardwareLink(bus, journal, on_lost=on_lost, on_state=on_state)
        link.start()
        procs = (
            spawn_proxies(endpoints[0], bus.keys.prefix, out, args=proxy_args, secure=secure)
            if mode == "embedded"
            else []
        )
        started = {d: list(a) for d, a in (proxy_args or {}).items()} if procs else {}
        session.append(
            cls(mode, endpoints, bus, link, queue, procs, sensed=sensed, proxy_args=started)
        )
        try:
            await link.wait_alive(wait_s)
            journal.log("info", "hardware", f"proxies alive ({mode}): {', '.join(link.devices)}")
            if run_id is not None:
                await session[0].take_leases()
        except BusError as exc:
            phases.refuse(str(exc))
            journal.log("error", "hardware", str(exc))
        except BaseException:  # cancelled (the user stopped the run): nothing left running
            await asyncio.shield(session[0].close())
            raise
        return session[0]

    async def take_leases(self) -> None:
        """Every proxy's lease for this run (``{"op": "lease"}``): BusError naming the owner
        when another run holds one."""
        for device in self.link.devices:
            reply = await self.queue.submit(device, {"op": "lease"}, timeout=5.0)
            if not reply.get("ok"):
                raise BusError(f"{device} proxy refused this run: {reply.get('error')}")
        self.leased = True

    async def heartbeat(self, period_s: float = LEASE_TTL_S / 8) -> None:
        """The run's heartbeat (``run/<run>/heartbeat``), which keeps its leases (a helper task
        of the run)."""
        run_id = self.queue.run_id
        assert run_id is not None
        key = self.bus.keys.run(run_id, "heartbeat")
        publisher: Any = self.bus.session.declare_publisher(key, encoding=JSON)
        seq = 0
        try:
            while True:
                seq += 1
                publisher.put(encode({"run": run_id, "seq": seq}))
                await asyncio.sleep(period_s)
        finally:
            publisher.undeclare()

    async def release_leases(self) -> None:
        """Give the proxies back (a proxy gone already needs nothing)."""
        if not self.leased:
            return
        self.leased = False
        for device in self.link.devices:
            if device in self.link.lost:
                continue
            with contextlib.suppress(BusError):  # after a halt too: not through the queue
                await self.bus.request(
                    self.bus.keys.hw(device, "cmd"), {"op": "release"}, 2.0, self.queue.attachment
                )

    def executor(
        self, exp: Experiment, cond: ConditioningAgent, memo: ConditioningMemo
    ) -> Executor:
        """Execute the conditioned grasp of ``cond`` on the proxies; then ask each proxy for its
        own account (not a sampled state) for the summary."""

        async def execute(outcome: ConditioningOutcome) -> bool:
            assert cond.hand is not None
            self.executing = True  # intermediate states are the planning's: no more of them
            cfg, act = exp.config.execution, exp.config.actuation
            self.execution = await execute_grasp(
                self.queue,
                exp.models,
                cond.object.cs,
                cond.hand.frame,
                placement(exp),
                stiffness=cfg.stiffness,
                guarded=cfg.guarded,
                timeout_s=cfg.timeout_s,
                memo=memo,
                mass=None if act is None else act.mass,
                gravity=gravity(exp),
            )
            missed = [
                f"{f['name']} ({f.get('contact')})"
                for f in self.execution.get("fingers", [])
                if f.get("contact") != "tip"
            ]
            if act is not None and self.execution["ok"] and missed:
                # The object is not to be moved by a grasp some finger did not make.
                self.execution.update(
                    ok=False,
                    failed_step="grasp",
                    error="no fingertip contact sensed for " + ", ".join(missed),
                )
            for device in ("arm", "hand"):
                reply = await self.queue.submit(device, {"op": "status"}, timeout=5.0)
                if reply.get("ok"):
                    self.proxy_status[device] = reply["state"]
            return bool(self.execution["ok"])

        return execute

    async def send_intermediate(self, exp: Experiment, board: Blackboard) -> None:
        """Send each new hand frame to the arm as it is planned (latest first; planning never
        waits)."""
        view = board.view("intermediate", reads={"hand_frame"})
        where = placement(exp)
        while True:
            await view.changed(["hand_frame"])
            if self.executing:
                return  # the hand frame is the grasp's now: the arm holds it where it is
            hf = view.need(HAND_FRAME)
            frame = Transform.from_quaternion(hf.quaternion_xyzw, hf.position)
            try:
                cmd = {"op": "move", "val": val_for_hand_frame(where, frame)}
                await self.queue.submit("arm", cmd)
            except HardwareAborted:
                return

    def summary(self) -> dict[str, Any]:
        """The summary's ``hardware`` block."""
        link = self.link
        return {
            "mode": self.mode,
            "endpoints": self.endpoints,
            "proxy_args": self.proxy_args,
            "lost": dict(link.lost),
            "proxies": {
                d: {
                    k: self.proxy_status.get(d, link.states[d]).get(k)
                    for k in ("seq", "received", "rejected", "executed", "failed")
                }
                for d in link.devices
                if d in link.states
            },
            "execution": None
            if self.execution is None
            else {k: v for k, v in self.execution.items() if k != "steps"},
        }

    def sensed_summary(self) -> dict[str, Any] | None:
        """The summary's ``sensed`` block (null unless a simulated hand sensed the object)."""
        return None if self.sensed is None else self.sensed.summary()

    async def close(self) -> None:
        """The run is over: stop the proxies we spawned (the run closes its bus)."""
        self.finished = True
        self.link.closing()
        await self.release_leases()
        if self.procs:
            await asyncio.to_thread(stop_processes, self.procs)
