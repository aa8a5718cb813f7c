"""Choices that ignore round-off: ties within the tolerance go to the first candidate."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mansoc.domain.decisions import ABS, REL, best_improving, best_index, improves, tolerance


def test_tolerance_is_relative_with_an_absolute_floor() -> None:
    assert tolerance(10.0) == pytest.approx(10.0 * REL)
    assert tolerance(-10.0) == pytest.approx(10.0 * REL)
    assert tolerance(0.0) == ABS


def test_an_improvement_below_the_tolerance_is_none() -> None:
    assert not improves(1.0 - 0.5e-9, 1.0)
    assert improves(1.0 - 2e-9, 1.0)
    assert not improves(1.0 + 0.5e-9, 1.0, maximize=True)
    assert improves(1.0 + 2e-9, 1.0, maximize=True)
    assert not improves(1.0, 1.0)


def test_tied_candidates_go_to_the_first() -> None:
    # The third is better by round-off only: the first of the tied wins.
    assert best_index([2.0, 1.0, 1.0 - 1e-14, 3.0]) == 1
    assert best_index([2.0, 1.0, 1.0 - 1e-6, 3.0]) == 2
    assert best_index([None, 5.0, 5.0 + 1e-13], maximize=True) == 1
    assert best_index([None, None]) is None
    assert best_index([]) is None


def test_best_improving_needs_a_real_improvement() -> None:
    assert best_improving([1.0 + 1e-12, 0.5], 1.0, maximize=True) is None
    assert best_improving([1.0 + 1e-12, 2.0, 2.0 + 1e-12], 1.0, maximize=True) == 1
    assert best_improving([0.9, 0.8, 0.8 - 1e-13], 1.0) == 1
    assert best_improving([None, 1.0], 1.0) is None


finite = st.floats(-1e6, 1e6, allow_nan=False)


@given(st.lists(st.one_of(st.none(), finite), max_size=12), st.floats(-1e-9, 1e-9))
def test_perturbing_every_score_by_round_off_keeps_the_choice(
    scores: list[float | None], eps: float
) -> None:
    """Scores that differ by a few ulps (another BLAS) make the same choice, unless a score
    sits right at the tie boundary of the best — which round-off cannot reach from well
    inside or outside it."""
    k = best_index(scores)
    perturbed = [None if s is None else s * (1 + eps * 1e-6) for s in scores]
    best = min((s for s in scores if s is not None), default=None)
    near_boundary = best is not None and any(
        s is not None and math.isclose(abs(s - best), tolerance(best), rel_tol=1e-3, abs_tol=1e-18)
        for s in scores
    )
    if not near_boundary:
        assert best_index(perturbed) == k


def test_compare_sorts_ties_in_the_given_order() -> None:
    import functools

    from mansoc.domain.decisions import compare

    scores = [3.0, 1.0 + 1e-13, 2.0, 1.0]
    order = sorted(range(4), key=functools.cmp_to_key(lambda a, b: compare(scores[a], scores[b])))
    assert order == [1, 3, 2, 0]  # 1 and 3 tie: the first given stays first
    assert compare(2.0, 1.0, maximize=True) == -1
    assert compare(1.0, 1.0 + 1e-12) == 0
