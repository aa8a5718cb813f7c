"""What the hand is sent to follow the plan: each fingertip's site and grip in the hand frame.

The blackboard holds the fingers (joints and fingertips in the object frame), the hand frame
and the grip forces (object frame). :func:`fingertip_goals` turns them into the hand's goals —
per finger its site and distal direction in the hand frame and its grip as a hand-frame force —
for :meth:`~mansoc.society.ports.HandPort.track`. Actuation sends the Equilibrium
Prerogative's grips as the object moves; the regrasp agent sends the held subset's grips before
it lifts a finger, so the others carry the load the moment it lets go.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from mansoc.domain.geometry import Transform
from mansoc.domain.hand import HandModel
from mansoc.society.ports import FingertipGoal
from mansoc.society.state import FingersState

__all__ = ["fingertip_goals"]


def fingertip_goals(
    hand: HandModel,
    fingers: FingersState,
    frame: Transform,
    grips: Mapping[str, Sequence[float]],
) -> list[FingertipGoal]:
    """Each finger's goal: its fingertip and distal direction in the hand frame, and the grip
    of its contact (``grips``: contact name → force in the object frame; a contact without one
    gets none)."""
    to_hand = frame.inverse()
    goals: list[FingertipGoal] = []
    for f in fingers.fingers:
        if f.joints is None or f.tip is None:
            continue
        spec = hand.finger(f.name)
        distal = spec.mount.apply_vector(spec.model.distal_direction(np.array(f.joints)))
        grip = grips.get(f.contact or "")
        force = None if grip is None else to_hand.apply_vector(np.array(grip, dtype=float))
        goals.append((f.name, to_hand.apply(np.array(f.tip)), distal, force))
    return goals
