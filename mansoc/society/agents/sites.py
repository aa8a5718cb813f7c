"""Where a lifted finger goes back: the regrasp agent's search over the surface.

The candidate sites are a 3° grid around the contact's ring (its ``v``), each reached by the
finger from the current hand frame with link clearance; a site counts if the finger reaches it
inside the conditioning envelope (index and joint-limit weight). They are ranked by how far the
object can turn before the site leaves the envelope (the travel left in the direction of the
rotation), then by index — ties within the decisions tolerance keep the grid's order, so the
choice does not depend on round-off. :func:`replaceable_after` then tells which of them keep the
grasp ready for the next replacement.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

from mansoc.domain import decisions
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem
from mansoc.domain.hand import FingerReach
from mansoc.domain.partition import replaceable
from mansoc.society.agents.context import ConditioningModels
from mansoc.society.envelope import Envelope

__all__ = ["SITE_STEP", "ranked_sites", "replaceable_after", "site_reaches"]

SITE_STEP = math.radians(3.0)
"""The candidate sites' spacing about the ring (rad)."""

Site = tuple[int, float, float, float, FingerReach]  # travel, index, u, v, reach


def _site_order(a: Site, b: Site) -> int:
    """Candidate sites: more travel first, then the better index; indices tied within the
    decisions tolerance keep the grid's order (the sort is stable)."""
    if a[0] != b[0]:
        return -1 if a[0] > b[0] else 1
    return decisions.compare(a[1], b[1], maximize=True)


def _travel(within: list[bool], direction: int) -> list[int]:
    """For each site of a cyclic grid, how many further sites in ``direction`` stay within."""
    n = len(within)
    out = [0] * n
    if direction == 0 or all(within):
        return out
    start = next(k for k in range(n) if not within[k])
    run = 0
    for step in range(n):
        k = (start - direction * step) % n
        run = run + 1 if within[k] else 0
        out[k] = max(run - 1, 0)
    return out


def site_reaches(
    models: ConditioningModels, cs: ContactSystem, i: int, finger: str, frame: Transform
) -> list[FingerReach]:
    """``finger``'s reach of every grid site on contact ``i``'s ring, from ``frame``."""
    hand = models.hand
    assert hand is not None
    grid = np.arange(-math.pi, math.pi, SITE_STEP)
    sites = models.obj.surface.frame(grid, np.full_like(grid, float(cs.v[i])))
    return hand.reach_many(
        finger, [frame] * len(grid), sites.p - models.clearance * sites.n, models.virtual
    )


def ranked_sites(
    models: ConditioningModels,
    finger: str,
    reaches: Sequence[FingerReach],
    envelope: Envelope,
    direction: int,
    v: float,
) -> list[Site]:
    """The sites of :func:`site_reaches` inside the envelope, best first (module doc)."""
    hand = models.hand
    assert hand is not None
    grid = np.arange(-math.pi, math.pi, SITE_STEP)
    model = hand.model.finger(finger).model
    within: list[FingerReach | None] = [
        r
        if r.reachable
        and r.index >= envelope.min_index
        and float(model.joint_limit_weight(r.joints)) >= envelope.min_joint_weight
        else None
        for r in reaches
    ]
    travel = _travel([r is not None for r in within], direction)
    candidates = [
        (travel[k], r.index, float(grid[k]), v, r) for k, r in enumerate(within) if r is not None
    ]
    candidates.sort(key=functools.cmp_to_key(_site_order))
    return candidates


def replaceable_after(
    models: ConditioningModels,
    moved: ContactSystem,
    external: np.ndarray,
    min_grip: float,
    cone_margin: float = 0.0,
    held_grip: float | None = None,
    tilt_deg: float = 0.0,
) -> list[int] | None:
    """None where ``moved`` misses the task or cannot hold the load (``min_grip`` on every
    contact); else the contacts that could each be replaced in turn (some subset without it
    holds, ``held_grip`` on each of its contacts, the load tilted ``tilt_deg`` too); every grip
    ``cone_margin`` of μ inside its cone."""
    if moved.evaluate(models.task).error > models.tolerance:
        return None
    if not moved.equilibrium(external, min_normal=min_grip, cone_margin=cone_margin).feasible:
        return None
    return replaceable(
        moved,
        models.task,
        external,
        min_normal=min_grip if held_grip is None else held_grip,
        tolerance=models.tolerance,
        cone_margin=cone_margin,
        tilt_deg=tilt_deg,
    )
