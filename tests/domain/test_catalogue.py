"""Approaches for the catalogue: the icosphere, the hand's placement facing the object, the
palm's clearance and where the fingers start."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mansoc import experiment
from mansoc.domain.catalogue import (
    approach_sphere,
    grip_centre,
    hand_placement,
    nominal_tips,
    palm_clear,
    roll_angles,
    start_points,
)
from tests.conftest import CONFIGS


@pytest.fixture(scope="module")
def fig10(cache_dir: Path) -> experiment.Experiment:
    return experiment.load(CONFIGS / "fig10_four_fingers.yaml", progress=False)


@pytest.mark.parametrize(("level", "count"), [(0, 12), (1, 42), (2, 162), (3, 642)])
def test_the_icosphere_has_the_geodesic_counts(level: int, count: int) -> None:
    v, f = approach_sphere(level)
    assert v.shape == (count, 3)
    assert len(f) == 2 * count - 4  # Euler: a closed triangulated sphere
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-15)
    # The six axis directions are approaches from level 1 on (the paper's ±x, ±y, ±z).
    if level >= 1:
        for axis in np.vstack([np.eye(3), -np.eye(3)]):
            assert np.min(np.linalg.norm(v - axis, axis=1)) < 1e-12


def test_bad_levels_and_rolls_are_refused() -> None:
    with pytest.raises(ValueError, match="level"):
        approach_sphere(4)
    with pytest.raises(ValueError, match="roll"):
        roll_angles(0)
    np.testing.assert_allclose(np.degrees(roll_angles(4)), [0, 90, 180, 270])


def test_fig10s_own_placement_is_an_approach(fig10: experiment.Experiment) -> None:
    """The approach −x rolled by 90° is fig10's hand orientation exactly, and its grip centre
    sits 9.3 mm from where fig10 puts the hand."""
    assert fig10.hand is not None
    assert fig10.hand_frame is not None
    frame = hand_placement(fig10.hand, np.array([-1.0, 0.0, 0.0]), math.radians(90))
    np.testing.assert_allclose(frame.rotation, fig10.hand_frame.rotation, atol=1e-12)
    assert np.linalg.norm(frame.translation - fig10.hand_frame.translation) < 0.0095
    np.testing.assert_allclose(frame.apply(grip_centre(fig10.hand)), 0.0, atol=1e-15)
    assert palm_clear(fig10.obj.surface, fig10.hand, frame, 0.003)


@given(
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
        lambda a: float(np.linalg.norm(a)) > 0.1
    ),
    st.floats(-math.pi, math.pi),
)
def test_a_placement_faces_the_object(
    fig10: experiment.Experiment, a: list[float], roll: float
) -> None:
    hand = fig10.hand
    assert hand is not None
    d = np.array(a) / np.linalg.norm(a)
    frame = hand_placement(hand, d, roll)
    r = frame.rotation
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(r[:, 2], -d, atol=1e-12)  # the palm's grasping side faces in
    np.testing.assert_allclose(frame.apply(grip_centre(hand)), 0.0, atol=1e-12)
    # The palm stands on the approach's side: its origin is along +a from the grip centre.
    assert float(frame.translation @ d) > 0.05
    # A roll turns the fingers about the approach and nothing else.
    turned = hand_placement(hand, d, roll + math.pi / 2)
    np.testing.assert_allclose(turned.rotation[:, 2], r[:, 2], atol=1e-12)
    assert abs(float(turned.rotation[:, 0] @ r[:, 0])) < 1e-12


def test_an_approach_along_an_infinite_cylinders_axis_is_blocked(
    fig10: experiment.Experiment,
) -> None:
    assert fig10.hand is not None
    for a in ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]):
        frame = hand_placement(fig10.hand, np.array(a), 0.0)
        assert not palm_clear(fig10.obj.surface, fig10.hand, frame, 0.003)


def test_fingers_start_on_the_surface_where_they_reach_best(
    fig10: experiment.Experiment,
) -> None:
    """At fig10's approach every finger's start is a surface point its workspace reaches,
    better than the nominal tip's own closest point."""
    hand = fig10.hand
    assert hand is not None
    frame = hand_placement(hand, np.array([-1.0, 0.0, 0.0]), math.radians(90))
    starts = start_points(hand, frame, fig10.obj.surface)
    np.testing.assert_allclose(np.hypot(starts[:, 0], starts[:, 1]), 0.0508, atol=1e-12)
    tips = nominal_tips(hand, frame)
    for k, name in enumerate(hand.model.finger_names):
        at = hand.index_field(name, frame, starts[k])
        assert at > 0.0
        u, v = fig10.obj.surface.closest(tips[k][None, :])
        nearest = fig10.obj.surface.frame(u, v).p[0]
        assert at >= hand.index_field(name, frame, nearest)
    # The three fingers stand apart along the axis, as fig10's do; the thumb opposes them.
    assert np.ptp(starts[:3, 2]) > 0.04
    assert float(starts[3, :2] @ starts[0, :2]) < 0.0
