"""The Object Prerogative's reach check against the Finger Prerogative's reaches."""

from __future__ import annotations

import numpy as np

from mansoc import experiment
from mansoc.society.agents.context import reach_all, reach_every
from tests.conftest import CONFIGS


def test_reach_every_is_reach_alls_verdict() -> None:
    """Over sites that some fingers reach and some do not, and subsets of the contacts."""
    exp = experiment.load(CONFIGS / "fig10_four_fingers.yaml", progress=False)
    models, start = exp.models, exp.contacts
    assert models.hand_frame is not None
    rng = np.random.default_rng(7)
    verdicts = set()
    for _ in range(60):
        cs = start.moved(start.u + rng.normal(0, 0.3, len(start)), start.v)
        for only in ((0, 1, 2, 3), (0, 3), (2,)):
            expected = all(
                r.reachable for r in reach_all(models, models.hand_frame, cs, only).values()
            )
            assert reach_every(models, models.hand_frame, cs, only) == expected
            verdicts.add(expected)
    assert verdicts == {True, False}  # both verdicts were tested
