"""The compiled and the numpy paths condition every shipped experiment alike, end to end."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mansoc import experiment
from mansoc.domain import kernels
from mansoc.society.blackboard import Entry
from tests.conftest import CONFIGS

pytestmark = pytest.mark.skipif(not kernels.enabled(), reason="numba unavailable")


def _outcome(path: Path, compiled: bool) -> tuple[str, int, float, float | None, np.ndarray]:
    exp = experiment.load(path, progress=False)
    writes: list[Entry] = []
    with kernels.using(compiled):
        out, cs = experiment.condition(exp, on_write=writes.append)
    errors = [e.value.error for e in writes if e.key == "task_error"]
    scores = [e.value.score for e in writes if e.key == "hand_score"]
    return out.status, out.iterations, errors[-1], scores[-1] if scores else None, cs.u


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.stem)
def test_both_paths_reach_the_same_outcome(path: Path) -> None:
    """Same status, the same number of iterations, the same error, hand score and sites to
    round-off: the kernels restate the numpy definitions, they do not change the planner."""
    fast, ref = _outcome(path, True), _outcome(path, False)
    assert fast[:2] == ref[:2]
    assert fast[2] == pytest.approx(ref[2], rel=1e-9, abs=1e-20)
    if ref[3] is None:
        assert fast[3] is None
    else:
        assert fast[3] == pytest.approx(ref[3], rel=1e-9, abs=1e-20)
    np.testing.assert_allclose(fast[4], ref[4], rtol=0, atol=1e-8)
