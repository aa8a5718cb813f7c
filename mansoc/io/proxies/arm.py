"""The PUMA 560 proxy: VAL II text in, a simulated joint trajectory with speed limits out.

Commands (JSON): ``{"op": "move", "val": "<VAL II>"}`` runs the program — ``SPEED``, ``SET``
and ``MOVE``/``MOVES`` (both joint-interpolated here) — checking each location with the domain's
inverse kinematics (reachability, joint limits, nearest the current posture) before anything
moves; ``{"op": "status"}`` answers the state at once. The arm moves every joint at once, timed
by the slowest joint at its speed limit scaled by ``SPEED`` (default 50%), and replies when the
move is done. State: joint angles, the tool pose, moving or not.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np

from mansoc.domain.arm import Puma560
from mansoc.domain.val2 import Move, SetLocation, Speed, parse_val, trans_to_matrix
from mansoc.errors import UnreachableError, ValSyntaxError
from mansoc.io.bus import BusConfig
from mansoc.io.proxies.base import CommandError, Proxy, require
from mansoc.io.proxies.commands import MoveCommand, StatusCommand, parse_command

__all__ = ["MAX_JOINT_SPEED", "ArmProxy"]

MAX_JOINT_SPEED = np.array([1.4, 1.4, 1.4, 2.5, 2.5, 2.5])  # rad/s at SPEED 100
MAX_MOVES_PER_PROGRAM = 64


class ArmProxy(Proxy):
    device = "arm"

    def __init__(self, config: BusConfig, rate_hz: float = 50.0, time_scale: float = 1.0) -> None:
        super().__init__(config, rate_hz)
        self.arm = Puma560()
        self.q = self.arm.q_ready.copy()
        self.moving = False
        self.speed = 50.0
        self.time_scale = time_scale
        self._qlock = threading.Lock()

    def validate(self, command: dict[str, Any]) -> dict[str, Any]:
        cmd = parse_command("arm", command)
        if isinstance(cmd, StatusCommand):
            return {"op": "status"}
        assert isinstance(cmd, MoveCommand)
        try:
            program = parse_val(cmd.val)
        except ValSyntaxError as exc:
            raise CommandError(f"VAL II: {exc}") from None
        moves = [c for c in program if isinstance(c, Move)]
        require(bool(moves), "the program has no MOVE")
        require(len(moves) <= MAX_MOVES_PER_PROGRAM, "too many moves in one program")
        # Plan every move before executing any: a bad location anywhere rejects the whole program.
        locations: dict[str, np.ndarray] = {}
        plan: list[tuple[np.ndarray, float]] = []
        q = self.q.copy()
        speed = self.speed
        for c in program:
            if isinstance(c, SetLocation):
                locations[c.name] = trans_to_matrix(c.trans)
            elif isinstance(c, Speed):
                speed = c.percent
            else:
                try:
                    q = self.arm.ik(locations[c.name], q_ref=q)
                except UnreachableError as exc:
                    raise CommandError(f"location {c.name!r}: {exc}") from None
                plan.append((q, speed))
        return {"op": "move", "plan": plan}

    def execute(self, command: dict[str, Any]) -> dict[str, Any]:
        t0 = time.monotonic()
        for target, speed in command["plan"]:
            self._move_to(target, speed)
        pose = self.arm.fk(self.q)
        return {
            "q": [float(x) for x in self.q],
            "pose": [[float(x) for x in row] for row in pose],
            "duration_s": time.monotonic() - t0,
        }

    def _move_to(self, target: np.ndarray, speed: float) -> None:
        self.speed = speed
        start = self.q.copy()
        vmax = MAX_JOINT_SPEED * speed / 100.0
        duration = float(np.max(np.abs(target - start) / vmax)) / self.time_scale
        period = 1.0 / 200.0
        t0 = time.monotonic()
        self.moving = True
        try:
            while True:
                s = 1.0 if duration <= 0 else min(1.0, (time.monotonic() - t0) / duration)
                with self._qlock:
                    self.q = start + s * (target - start)
                if s >= 1.0:
                    return
                time.sleep(period)
        finally:
            self.moving = False

    def sensed(self) -> dict[str, Any]:
        with self._qlock:
            q = self.q.copy()
        return {
            "q": [float(x) for x in q],
            "q_deg": [round(math.degrees(float(x)), 4) for x in q],
            "tool_position": [float(x) for x in self.arm.fk(q)[:3, 3]],
            "moving": self.moving,
            "speed": self.speed,
        }
