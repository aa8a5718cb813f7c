"""What the society may ask of the hardware, without knowing how it is reached.

Agents never touch the bus: an agent that must move the hand is given a :class:`HandPort`, and
the io layer supplies one that goes through the command queue (``None`` without hardware).
Every call returns when the hand has done it (or raises when it could not) — except a streamed
``track`` (``wait=False``), which returns at once: the set-point goes to the hand as soon as the
one before it is answered, a newer one replacing it if it has not gone yet (the latest wins), so
a control loop runs at its own rate, not the hand's round trip. Whatever is asked next (a lift,
a placement, a waited track) supersedes a set-point not yet sent and goes after the one on its
way; a streamed set-point the hand refused is raised by the next call. A refusal is
:class:`HandRefused`: the hand carried out nothing of that command (a plan the hand would not
take), which the agents tell from a hand that is gone.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from mansoc.errors import MansocError

__all__ = ["FingertipGoal", "HandPort", "HandRefused", "Placed"]

FloatArray = NDArray[np.float64]

FingertipGoal = tuple[str, FloatArray, FloatArray, FloatArray | None]
"""A finger's name, its site and distal direction (hand frame) and its grip (N, hand frame;
None: none planned)."""

Placed = dict[str, Any]
"""The hand's report of a placed finger: ``contact`` (e.g. 'tip'), ``joints`` (rad) and
``tip`` (hand frame, m) as sensed."""


class HandRefused(MansocError):
    """The hand refused a command (the reply's error): nothing of it was carried out."""


class HandPort(Protocol):
    async def track(self, goals: list[FingertipGoal], wait: bool = True) -> None:
        """Move the named fingertips to new sites, following held contacts, each with its
        grip (``wait=False``: streamed, see the module doc)."""
        ...

    async def lift(self, finger: str, postures: Sequence[FloatArray] = ()) -> None:
        """Take one finger off the object: joint-space moves through ``postures`` in order
        (none: the open posture)."""
        ...

    async def place(
        self,
        finger: str,
        site: FloatArray,
        distal: FloatArray,
        approach: FloatArray,
        standoff: float | None = None,
    ) -> Placed:
        """Put one finger back with a guarded move along ``approach`` from ``standoff`` metres
        out; returns what the hand sensed of it."""
        ...
