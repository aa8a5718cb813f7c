"""What the society may ask of the hardware, without knowing how it is reached.

Agents never touch the bus: an agent that must move the hand is given a :class:`HandPort`, and
the io layer supplies one that goes through the command queue (``None`` without hardware).
Every call returns when the hand has done it (or raises when it could not).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["HandPort"]

FloatArray = NDArray[np.float64]


class HandPort(Protocol):
    async def track(
        self, goals: list[tuple[str, FloatArray, FloatArray, FloatArray | None]]
    ) -> None:
        """Move the named fingertips to new sites (hand frame), following held contacts, each
        with its distal direction and its grip (the force to apply to the object, hand
        frame, N; None: none planned)."""
        ...

    async def lift(self, finger: str) -> None:
        """Take one finger off the object."""
        ...

    async def place(
        self, finger: str, site: FloatArray, distal: FloatArray, approach: FloatArray
    ) -> str:
        """Put one finger back with a guarded move; returns the sensed contact (e.g. 'tip')."""
        ...
