"""Plans that start from what the hand sensed: when actuation starts and after each regrasp.

A hand proxy reports in its state (the ``hw_hand`` entry) each finger's joints, fingertip
(hand frame) and contact; a simulated hand also reports the object's pose in the world (the
object frame at the start) and where each finger touches it (world frame). :class:`Sensing`
turns that into the planner's state, so the plan goes on from where the hand and the object
are rather than from where they were planned to be:

- the hand frame relative to the object as sensed, ``T_O_H = T_W_O⁻¹ T_W_H`` — ``T_W_H`` the
  palm as the hand reports it (a simulated palm follows the arm), or, from a hand that does not
  report it, the hand frame of the plan at the start, when the object frame was the world's;
- each contact under its fingertip, for a finger touching with it (the closest surface point
  of the sensed fingertip, in the object frame), so that the contact's virtual point — out by
  the clearance along the normal, where the plan puts the tip — is where the tip is;
- each finger's joints as sensed, clipped into their limits (its fingertip, links and weighted
  index from them, in the sensed frame), touching or not;
- the object's turn about its own axis as sensed (unwrapped about the planned one), which
  Actuation takes as its angle so that the turn is counted as the object made it.

Without an object pose (the kinematic hand) the object is where the plan has it and only the
fingers are read. Nothing here commands the hand; the planner's entries are rewritten under
the ``sensing`` view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mansoc.domain.geometry import Transform, turn_about_z
from mansoc.society.agents.actuation import frame_state
from mansoc.society.agents.context import (
    ConditioningMemo,
    ConditioningModels,
    contacts_state,
    finger_state,
)
from mansoc.society.blackboard import AgentView, Blackboard
from mansoc.society.state import (
    CONTACTS,
    FINGERS,
    HAND_FRAME,
    HW_HAND,
    FingersState,
    FingerState,
)

__all__ = ["Sensing"]


@dataclass
class Sensing:
    """Rebases the plan on the hand's sensed state (see the module doc)."""

    board: Blackboard
    models: ConditioningModels
    memo: ConditioningMemo
    world_hand: Transform | None = None  # T_W_H: the hand frame when the object was unturned
    turn_deg: float | None = None  # the object's sensed turn at the last rebase, until taken
    _view: AgentView = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._view = self.board.view(
            "sensing",
            reads={"hw_hand", "hand_frame", "contacts", "fingers"},
            writes={"hand_frame", "contacts", "fingers"},
        )

    def nominal(self, angle_deg: float) -> Transform | None:
        """The hand frame relative to the object had it turned ``angle_deg`` about its axis
        without drifting: ``Rz(−φ) T_W_H`` (None before the first rebase)."""
        if self.world_hand is None:
            return None
        return Transform.about_axis(2, -math.radians(angle_deg)) @ self.world_hand

    def object_position(self) -> np.ndarray | None:
        """Where the hand senses the object now, in the hand's own frame (m) — the arm may carry
        both; None without an object pose (the kinematic hand) or before the hand holds it."""
        sensed = self._view.read(HW_HAND)
        if sensed is None or not sensed.data.get("released"):
            return None
        pose = sensed.data.get("object_pose")
        if pose is None:
            return None
        where = np.asarray(pose["position"], dtype=float)
        palm = _pose(sensed.data, "palm_pose")
        return where if palm is None else palm.inverse().apply(where)

    def hand_time(self) -> float | None:
        """The hand's own clock (s), as a simulated hand reports it; None from a hand that
        does not."""
        sensed = self._view.read(HW_HAND)
        t = None if sensed is None else sensed.data.get("sim_time")
        return None if t is None else float(t)

    def sensed_turn(self, angle_deg: float) -> float | None:
        """The object's turn about its own axis as the hand senses it now (degrees, unwrapped
        about ``angle_deg``, the planned one); None without an object pose."""
        sensed = self._view.read(HW_HAND)
        world_object = None if sensed is None else _pose(sensed.data, "object_pose")
        return None if world_object is None else _unwrapped_turn(world_object, angle_deg)

    def take_turn(self) -> float | None:
        """The sensed turn of the last rebase, once (None: nothing new was sensed)."""
        turn, self.turn_deg = self.turn_deg, None
        return turn

    def rebase(self, angle_deg: float) -> bool:
        """Rewrite the hand frame, the contacts and the fingers from the latest sensed state
        (``angle_deg``: the object's planned turn); whether there was one to read."""
        sensed = self._view.read(HW_HAND)
        if sensed is None or not sensed.data.get("fingers"):
            return False
        data: dict[str, Any] = sensed.data
        m, hand = self.models, self.models.hand
        assert hand is not None
        planned = self.memo.frame_of(self._view.need(HAND_FRAME))
        if self.world_hand is None:
            self.world_hand = Transform.about_axis(2, math.radians(angle_deg)) @ planned
        world_object = _pose(data, "object_pose")
        frame = planned
        if world_object is not None:
            frame = world_object.inverse() @ (_pose(data, "palm_pose") or self.world_hand)
            self.turn_deg = _unwrapped_turn(world_object, angle_deg)
        contacts = self._view.need(CONTACTS)
        fingers: FingersState = self._view.need(FINGERS)
        cs = self.memo.contacts_from(m, contacts)
        by_name = {f["name"]: f for f in data["fingers"]}
        touched: list[int] = []
        tips: list[np.ndarray] = []
        states: dict[str, FingerState] = {}
        for i, c in enumerate(contacts.contacts):
            f = by_name.get(c.finger or "")
            if f is None or f.get("joints") is None:
                continue
            if f.get("contact") == "tip":
                # The contact under the fingertip: its virtual point (out by the clearance along
                # the normal) is then where the tip is, so following it does not move the
                # finger. A finger not touching with its tip keeps its contact, but its state
                # is its sensed joints in the sensed frame all the same (its fingertip, sent to
                # the hand, is then one the finger can reach).
                touched.append(i)
                tips.append(frame.apply(np.asarray(f["tip"], dtype=float)))
            # A simulated joint may sense a hair past its limit (the limit is a soft constraint
            # there): the plan works inside the limits, so its fingertip stays in the workspace
            # a hand proxy accepts.
            model = hand.model.finger(f["name"]).model
            joints = np.clip(np.asarray(f["joints"], dtype=float), model.joint_min, model.joint_max)
            index = model.weighted_index(joints[None, :])[0]
            states[f["name"]] = finger_state(hand, f["name"], c.name, joints, float(index), frame)
        written = frame_state(frame, contacts.iteration, "sensed")
        self.memo.frame_written(written, frame)
        self._view.write(HAND_FRAME, written)
        self._view.write(
            CONTACTS, contacts_state(m, cs.relocated(touched, tips), contacts.iteration)
        )
        self._view.write(
            FINGERS,
            FingersState(
                iteration=fingers.iteration,
                fingers=[states.get(f.name, f) for f in fingers.fingers],
            ),
        )
        return True


def _pose(data: dict[str, Any], key: str) -> Transform | None:
    """A pose the hand reports in the world (``object_pose``, ``palm_pose``); None: not
    reported."""
    pose = data.get(key)
    if pose is None:
        return None
    return Transform.from_quaternion(pose["quaternion_xyzw"], pose["position"])


def _unwrapped_turn(world_object: Transform, angle_deg: float) -> float:
    """The object's turn about its axis (degrees), the one nearest ``angle_deg``."""
    turn = math.degrees(turn_about_z(world_object.rotation))
    return angle_deg + math.remainder(turn - angle_deg, 360.0)
