"""A replaced finger's way round the object (mansoc.domain.approach.replacement_path): every
leg a straight joint-space line that keeps the links off the virtual object, the first leaving
the contact, the last ending a standoff out along the new site's normal."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mansoc.domain.approach import OPEN_POSTURE, STANDOFFS, replacement_path
from mansoc.domain.geometry import Transform
from mansoc.domain.hand import Hand, HandModel
from mansoc.domain.objects import Cylinder
from mansoc.domain.reach import links_clearance
from mansoc.domain.workspace import WorkspaceModel

FRAME = Transform.from_xyz_rpy((-0.085, -0.135, 0.0), (90, 0, 90), degrees=True)  # rotate's
CLEARANCE = 0.003


@pytest.fixture(scope="module")
def hand(utah_mit: HandModel, workspace: WorkspaceModel) -> Hand:
    return Hand(utah_mit, {name: workspace for name in utah_mit.finger_names})


def _site(hand: Hand, name: str, surface: Cylinder, u_deg: float, v: float) -> tuple:
    f = surface.frame(np.radians([u_deg]), np.array([v]))
    r = hand.reach(name, FRAME, f.p[0] - CLEARANCE * f.n[0], surface.inflated(CLEARANCE))
    assert r.reachable, (name, u_deg)
    return r.joints, f.n[0], f.p[0] - CLEARANCE * f.n[0]


def _clear(hand: Hand, name: str, a: np.ndarray, b: np.ndarray, surface: Cylinder) -> float:
    path = a + np.linspace(0.0, 1.0, 41)[:, None] * (b - a)
    pts = hand.finger_points_many([name] * len(path), FRAME, path)
    return float(
        min(links_clearance(pts, surface).min(), surface.signed_distance(pts[:, -1]).min())
    )


@pytest.mark.parametrize(
    ("name", "v", "start", "end"),
    [("ring", -0.03, 140.0, 90.0), ("middle", 0.0, 135.0, 95.0), ("index", 0.03, 145.0, 90.0)],
)
def test_a_replaced_finger_goes_round_the_virtual_object(
    hand: Hand, name: str, v: float, start: float, end: float
) -> None:
    """rotate's hand frame: from a contact near the end of the finger's arc back to its start
    (sites in the hand frame's angles about the cylinder, object unturned)."""
    surface = Cylinder(0.0508)
    virtual = surface.inflated(CLEARANCE)
    q0, n0, _ = _site(hand, name, surface, start, v)
    q1, n1, site = _site(hand, name, surface, end, v)
    path = replacement_path(hand, name, FRAME, q0, n0, q1, n1, surface, clearance=CLEARANCE)
    assert path is not None
    assert path.standoff in STANDOFFS
    legs = (q0, *path.postures)
    # Leaving the contact: every posture after the first clear of the real surface.
    first = legs[0] + np.linspace(0.0, 1.0, 41)[1:, None] * (legs[1] - legs[0])
    pts = hand.finger_points_many([name] * len(first), FRAME, first)
    assert links_clearance(pts, surface).min() > 0
    assert surface.signed_distance(pts[:, -1]).min() > 0
    for a, b in itertools.pairwise(legs[1:]):  # then off the virtual object
        assert _clear(hand, name, a, b, virtual) > 0
    # The last posture: the tip the standoff out along the new normal, every link clear.
    tip = hand.finger_points(name, FRAME, path.postures[-1])[-1]
    np.testing.assert_allclose(tip, site - path.standoff * n1, atol=1e-6)
    assert hand.link_clearance(name, FRAME, path.postures[-1], virtual) >= 0


def test_a_finger_off_the_object_starts_from_the_open_posture(hand: Hand) -> None:
    surface = Cylinder(0.0508)
    q1, n1, _ = _site(hand, "middle", surface, 100.0, 0.0)
    path = replacement_path(hand, "middle", FRAME, None, n1, q1, n1, surface, clearance=CLEARANCE)
    assert path is not None
    np.testing.assert_allclose(path.postures[0], OPEN_POSTURE)


def test_no_approach_from_inside_the_object(hand: Hand) -> None:
    """Standoffs along the wrong way of the normal are all inside the object: no path."""
    surface = Cylinder(0.0508)
    q0, n0, _ = _site(hand, "middle", surface, 130.0, 0.0)
    q1, n1, _ = _site(hand, "middle", surface, 100.0, 0.0)
    assert (
        replacement_path(hand, "middle", FRAME, q0, n0, q1, -n1, surface, clearance=CLEARANCE)
        is None
    )
