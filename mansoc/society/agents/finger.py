"""The Finger Prerogative: each finger's reach and conditioning at the current state.

It watches ``contacts`` and ``hand_frame`` and, on request, writes ``fingers``: for every
contact made by a finger, whether the finger reaches it on the virtual object (the workspace
model's stored solution refined by Newton steps), with which joints, and its weighted index.
"""

from __future__ import annotations

from mansoc.society.agent import Agent
from mansoc.society.agents.context import ConditioningMemo, ConditioningModels, reach_all
from mansoc.society.blackboard import Blackboard
from mansoc.society.scheduler import Scheduler
from mansoc.society.state import (
    CONTACTS,
    FINGERS,
    HAND_FRAME,
    ContactsState,
    FingersState,
    FingerState,
    HandFrameState,
)

__all__ = ["FingerPrerogative"]


class FingerPrerogative(Agent[int, FingersState]):
    """Reports whether the proposed state violates any finger's workspace."""

    name = "finger"
    priority = 1
    reads = frozenset({"contacts", "hand_frame"})
    writes = frozenset({"fingers"})

    def __init__(
        self,
        board: Blackboard,
        scheduler: Scheduler,
        models: ConditioningModels,
        memo: ConditioningMemo | None = None,
        **kwargs: object,
    ) -> None:
        resources = tuple(f"finger:{f}" for f in models.fingers if f is not None)
        super().__init__(board, scheduler, resources=resources, **kwargs)  # type: ignore[arg-type]
        self.models = models
        self.memo = memo if memo is not None else ConditioningMemo()

    async def handle(self, request: int) -> FingersState:
        contacts: ContactsState | None = self.bb.read(CONTACTS)
        frame_state: HandFrameState | None = self.bb.read(HAND_FRAME)
        if contacts is None or frame_state is None or self.models.hand is None:
            state = FingersState(iteration=request, fingers=[])
            self.bb.write(FINGERS, state)
            return state
        frame = self.memo.frame_of(frame_state)
        cs = self.memo.contacts_from(self.models, contacts)
        fingers = []
        for i, r in sorted(reach_all(self.models, frame, cs, memo=self.memo).items()):
            pts = r.points  # the joint points the reach found (None: it does not reach)
            fingers.append(
                FingerState(
                    name=r.finger,
                    contact=self.models.names[i],
                    reachable=r.reachable,
                    joints=[float(x) for x in r.joints] if r.reachable else None,
                    index=float(r.index),
                    tip=[float(x) for x in pts[-1]] if pts is not None else None,
                    points=pts.tolist() if pts is not None else None,
                )
            )
        state = FingersState(iteration=request, fingers=fingers)
        self.bb.write(FINGERS, state)
        return state
