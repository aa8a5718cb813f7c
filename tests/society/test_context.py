"""The Object Prerogative's reach check against the Finger Prerogative's reaches."""

from __future__ import annotations

import numpy as np
import pytest

from mansoc import experiment
from mansoc.domain import kernels
from mansoc.domain.grasp import ContactSystem
from mansoc.society.agents.context import ConditioningModels, reach_all, reach_every
from tests.conftest import CONFIGS


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_reach_every_is_reach_alls_verdict(compiled: bool) -> None:
    """Over sites that some fingers reach and some do not, and subsets of the contacts, on
    either path."""
    exp = experiment.load(CONFIGS / "fig10_four_fingers.yaml", progress=False)
    models, start = exp.models, exp.contacts
    assert models.hand_frame is not None
    rng = np.random.default_rng(7)
    verdicts: set[bool] = set()
    with kernels.using(compiled):
        _verdicts(models, start, rng, verdicts)
    assert verdicts == {True, False}  # both verdicts were tested


def _verdicts(
    models: ConditioningModels, start: ContactSystem, rng: np.random.Generator, verdicts: set[bool]
) -> None:
    assert models.hand_frame is not None
    for _ in range(60):
        cs = start.moved(start.u + rng.normal(0, 0.3, len(start)), start.v)
        for only in ((0, 1, 2, 3), (0, 3), (2,)):
            expected = all(
                r.reachable for r in reach_all(models, models.hand_frame, cs, only).values()
            )
            assert reach_every(models, models.hand_frame, cs, only) == expected
            verdicts.add(expected)
