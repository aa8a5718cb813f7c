"""Executing a conditioned grasp on the proxies (the end of a conditioning run).

The hand frame goes to the arm as a homogeneous transform turned into VAL II: the flange pose
``T_W_6 = T_W_O · T_O_H · T_6_H⁻¹`` (object in the world, hand frame on the object, hand on the
flange). The contacts go to the hand, per finger, as the contact site on the virtual object and
the last phalange's direction in the hand frame, a 3×3 Cartesian stiffness, and the approach
direction (the inward normal) for the guarded move that makes the actual contact. The sequence
is: open the hand, move the arm, tell the hand where the object is (and where it and the hand
sit on the arm, so that a simulated palm follows the arm's state), preshape, grasp. The
preshape takes each finger in a straight joint-space move to a posture whose tip is a standoff
out along the contact normal (3 cm, or less where the finger cannot reach that far), checked
clear of the object on the way; the grasp then comes in along the normal from there.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mansoc.domain.approach import OPEN_POSTURE, Approach, approach_posture
from mansoc.domain.arm import Puma560
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem
from mansoc.domain.mesh import MeshObject
from mansoc.domain.val2 import to_val
from mansoc.io.hardware import CommandQueue
from mansoc.society.agents.context import ConditioningMemo, ConditioningModels, reach_all
from mansoc.society.ports import FingertipGoal, HandRefused, Placed

__all__ = [
    "Placement",
    "QueueHandPort",
    "approaches",
    "execute_grasp",
    "grasp_command",
    "object_command",
    "preshape_command",
    "val_for_hand_frame",
]


@dataclass(frozen=True, eq=False)
class Placement:
    """The object in the world (``T_W_O``) and the hand on the arm's flange (``T_6_H``)."""

    object_in_world: Transform
    hand_on_flange: Transform

    @classmethod
    def default(cls, start_frame: Transform, hand_on_flange: Transform) -> Placement:
        """The object where the arm at its ready posture holds the hand at ``start_frame``."""
        arm = Puma560()
        flange = Transform.from_matrix(arm.fk(arm.q_ready))
        return cls(flange @ hand_on_flange @ start_frame.inverse(), hand_on_flange)

    def flange_pose(self, hand_frame: Transform) -> Transform:
        return self.object_in_world @ hand_frame @ self.hand_on_flange.inverse()


def val_for_hand_frame(placement: Placement, hand_frame: Transform, speed: float = 50.0) -> str:
    return to_val(placement.flange_pose(hand_frame).matrix, "grasp", speed=speed)


def object_command(
    models: ConditioningModels,
    hand_frame: Transform,
    mass: float | None = None,
    gravity: Any = None,
    placement: Placement | None = None,
) -> dict[str, Any]:
    """The hand's ``object`` command: the shape (a mesh's vertices and faces), where the hand
    is, and what a simulated hand needs besides (the friction μ planned with, the mass when
    the run knows it, where the object and the hand sit on the arm, for its palm to follow the
    arm)."""
    surface = models.obj.surface
    cmd: dict[str, Any] = {
        "op": "object",
        "shape": surface.shape_name,
        "hand_frame": hand_frame.to_json(),
        "friction": float(models.obj.contact_model.friction),
    }
    if isinstance(surface, MeshObject):  # the surface itself: the proxy has no file
        cmd["mesh"] = {
            "vertices": surface.mesh.vertices.tolist(),
            "faces": surface.mesh.faces.tolist(),
        }
    else:
        cmd.update(surface.parameters)
    if mass is not None:
        cmd["mass"] = float(mass)
    if gravity is not None:
        cmd["gravity"] = [float(g) for g in gravity]
    if placement is not None:
        cmd["arm"] = {
            "object_in_world": placement.object_in_world.to_json(),
            "hand_on_flange": placement.hand_on_flange.to_json(),
        }
    return cmd


def approaches(
    models: ConditioningModels,
    cs: ContactSystem,
    hand_frame: Transform,
    memo: ConditioningMemo | None = None,
) -> dict[str, Approach | None]:
    """Each finger's :func:`~mansoc.domain.approach.approach_posture` to its planned contact."""
    hand = models.hand
    assert hand is not None
    return {
        r.finger: approach_posture(
            hand,
            r.finger,
            hand_frame,
            r.joints,
            cs.frame.n[i],
            models.obj.surface,
            clearance=models.clearance,
        )
        for i, r in sorted(reach_all(models, hand_frame, cs, memo=memo).items())
    }


def preshape_command(plans: dict[str, Approach | None], *, timeout_s: float) -> dict[str, Any]:
    """The joint-space moves to each finger's approach posture (a finger without one keeps the
    open posture and comes at its site from the proxy's default standoff)."""
    postures = {
        name: [float(x) for x in (OPEN_POSTURE if plan is None else plan.posture)]
        for name, plan in plans.items()
    }
    return {"op": "preshape", "postures": postures, "timeout_s": timeout_s}


def grasp_command(
    models: ConditioningModels,
    cs: ContactSystem,
    hand_frame: Transform,
    *,
    stiffness: float,
    guarded: bool,
    timeout_s: float,
    plans: dict[str, Approach | None] | None = None,
    memo: ConditioningMemo | None = None,
) -> dict[str, Any]:
    hand = models.hand
    assert hand is not None
    to_hand = hand_frame.inverse()
    fingers = []
    for i, r in sorted(reach_all(models, hand_frame, cs, memo=memo).items()):
        spec = hand.model.finger(r.finger)
        site = spec.mount.apply(spec.model.fk(r.joints))
        distal = spec.mount.apply_vector(spec.model.distal_direction(r.joints))
        approach = to_hand.apply_vector(cs.frame.n[i])
        fingers.append(
            {
                "name": r.finger,
                "site": [float(x) for x in site],
                "distal": [float(x) for x in distal],
                "stiffness": (np.eye(3) * stiffness).tolist(),
                "approach": [float(x) for x in approach],
            }
        )
        plan = None if plans is None else plans.get(r.finger)
        if plan is not None:
            fingers[-1]["standoff"] = plan.standoff
    return {"op": "grasp", "fingers": fingers, "guarded": guarded, "timeout_s": timeout_s}


async def execute_grasp(
    queue: CommandQueue,
    models: ConditioningModels,
    cs: ContactSystem,
    hand_frame: Transform,
    placement: Placement,
    *,
    stiffness: float,
    guarded: bool,
    timeout_s: float,
    memo: ConditioningMemo | None = None,
    mass: float | None = None,
    gravity: Any = None,
) -> dict[str, Any]:
    """Run the conditioned state on the proxies (the fingers' reaches the run's ``memo``
    remembers); the replies, and whether every step went well."""
    steps: dict[str, Any] = {}
    plans = approaches(models, cs, hand_frame, memo)
    plan: list[tuple[str, str, dict[str, Any]]] = [
        ("hand", "open", {"op": "open", "timeout_s": timeout_s}),
        ("arm", "move", {"op": "move", "val": val_for_hand_frame(placement, hand_frame)}),
        ("hand", "object", object_command(models, hand_frame, mass, gravity, placement)),
        ("hand", "preshape", preshape_command(plans, timeout_s=timeout_s)),
        (
            "hand",
            "grasp",
            grasp_command(
                models,
                cs,
                hand_frame,
                stiffness=stiffness,
                guarded=guarded,
                timeout_s=timeout_s,
                plans=plans,
                memo=memo,
            ),
        ),
    ]
    for device, name, command in plan:
        reply = await queue.submit(device, command, timeout=timeout_s + 30.0)
        steps[name] = reply
        if not reply.get("ok"):
            return {"ok": False, "failed_step": name, "error": reply.get("error"), "steps": steps}
    fingers = steps["grasp"].get("fingers", [])
    return {
        "ok": True,
        "steps": steps,
        "arm_q": steps["move"].get("q"),
        "contacts_made": sum(1 for f in fingers if f.get("contact") == "tip"),
        "fingers": [
            {k: f.get(k) for k in ("name", "status", "contact", "tension")} for f in fingers
        ],
    }


@dataclass
class QueueHandPort:
    """The society's :class:`~mansoc.society.ports.HandPort`, through the command queue."""

    queue: CommandQueue
    stiffness: float = 200.0
    timeout_s: float = 10.0
    _sender: asyncio.Task[None] | None = field(default=None, init=False, repr=False)
    _pending: dict[str, Any] | None = field(default=None, init=False, repr=False)
    _failed: BaseException | None = field(default=None, init=False, repr=False)

    async def _hand(self, command: dict[str, Any]) -> dict[str, Any]:
        # In the order asked: a streamed set-point not yet sent is superseded by this command,
        # the one on its way is answered first.
        self._pending = None
        await self.sent()
        return await self._submit(command)

    async def _submit(self, command: dict[str, Any]) -> dict[str, Any]:
        reply = await self.queue.submit("hand", command, timeout=self.timeout_s + 30.0)
        if not reply.get("ok"):
            raise HandRefused(f"hand refused {command['op']}: {reply.get('error')}")
        return reply

    async def sent(self) -> None:
        """Until every streamed set-point is answered; raises what a streamed one raised."""
        if self._sender is not None:
            await asyncio.shield(self._sender)
        self._raise_failed()

    def _raise_failed(self) -> None:
        """Raise, once, what a streamed set-point raised."""
        failed, self._failed = self._failed, None
        if failed is not None:
            raise failed

    async def _send_streamed(self) -> None:
        """The latest streamed set-point, then the one that came meanwhile, until none is left."""
        try:
            while self._pending is not None and self._failed is None:
                command, self._pending = self._pending, None
                try:
                    await self._submit(command)
                except Exception as exc:  # raised by the next call
                    self._failed = exc
        finally:
            self._sender = None

    def _finger(self, name: str, site: Any, distal: Any, approach: Any = None) -> dict[str, Any]:
        cmd: dict[str, Any] = {
            "name": name,
            "site": [float(x) for x in site],
            "distal": [float(x) for x in distal],
            "stiffness": (np.eye(3) * self.stiffness).tolist(),
        }
        if approach is not None:
            cmd["approach"] = [float(x) for x in approach]
        return cmd

    async def track(self, goals: list[FingertipGoal], wait: bool = True) -> None:
        """Each finger to its site (hand frame) with its grip (N, hand frame, or None);
        ``wait=False``: streamed (:mod:`mansoc.society.ports`)."""
        fingers = []
        for name, site, distal, force in goals:
            cmd = self._finger(name, site, distal)
            if force is not None:
                cmd["force"] = [float(x) for x in force]
            fingers.append(cmd)
        command = {"op": "grasp", "fingers": fingers, "guarded": False, "timeout_s": self.timeout_s}
        if wait:
            await self._hand(command)
            return
        self._raise_failed()
        self._pending = command  # the latest wins: one not yet sent is dropped
        if self._sender is None:
            self._sender = asyncio.ensure_future(self._send_streamed())

    async def lift(self, finger: str, postures: Sequence[Any] = ()) -> None:
        if not postures:
            await self._hand({"op": "open", "fingers": [finger], "timeout_s": self.timeout_s})
        for q in postures:
            posture = {finger: [float(x) for x in q]}
            await self._hand({"op": "preshape", "postures": posture, "timeout_s": self.timeout_s})

    async def place(
        self, finger: str, site: Any, distal: Any, approach: Any, standoff: float | None = None
    ) -> Placed:
        cmd = self._finger(finger, site, distal, approach)
        if standoff is not None:
            cmd["standoff"] = float(standoff)
        reply = await self._hand(
            {"op": "grasp", "fingers": [cmd], "guarded": True, "timeout_s": self.timeout_s}
        )
        return dict(reply["fingers"][0])
