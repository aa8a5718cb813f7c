from __future__ import annotations

import numpy as np
import pytest

from mansoc.domain.geometry import Transform
from mansoc.domain.hand import Hand, HandModel
from mansoc.domain.workspace import WorkspaceModel


@pytest.fixture(scope="module")
def hand(utah_mit: HandModel, workspace: WorkspaceModel) -> Hand:
    # All four digits share one kinematic model, hence one workspace model.
    return Hand(utah_mit, {name: workspace for name in utah_mit.finger_names})


def test_four_fingers_with_mounts(utah_mit: HandModel) -> None:
    assert utah_mit.finger_names == ("index", "middle", "ring", "thumb")
    np.testing.assert_allclose(utah_mit.finger("index").mount.translation, [0.09, 0.03, 0.0])
    thumb = utah_mit.finger("thumb").mount
    # The thumb points out of the palm and curls toward the fingers.
    np.testing.assert_allclose(thumb.apply_vector([1, 0, 0]), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(thumb.apply_vector([0, 0, 1]), [1, 0, 0], atol=1e-12)
    with pytest.raises(KeyError):
        utah_mit.finger("pinky")


def test_reach_of_a_point_the_finger_places(hand: Hand) -> None:
    frame = Transform.from_xyz_rpy((0.02, -0.1, 0.01), (0.1, 0.2, 0.3))
    spec = hand.model.finger("middle")
    th = np.radians([5, 30, 45, 30])
    point_o = (frame @ spec.mount).apply(spec.model.fk(th))
    r = hand.reach("middle", frame, point_o)
    assert r.reachable
    np.testing.assert_allclose(
        hand.finger_points("middle", frame, r.joints)[-1], point_o, atol=1e-6
    )
    # The solution is at least as well conditioned as the posture that produced the point.
    assert r.index >= 0.99 * float(spec.model.weighted_index(th))


def test_far_point_is_not_reached(hand: Hand) -> None:
    r = hand.reach("thumb", Transform.identity(), [1.0, 1.0, 1.0])
    assert not r.reachable
    assert r.to_json()["joints"] is None
    assert hand.index_field("thumb", Transform.identity(), [1.0, 1.0, 1.0]) == 0.0


def test_missing_workspace_is_an_error(utah_mit: HandModel, workspace: WorkspaceModel) -> None:
    with pytest.raises(ValueError, match="workspace"):
        Hand(utah_mit, {"index": workspace})


def test_a_posture_through_the_object_does_not_reach(hand: Hand) -> None:
    """From the fig6 hand frame, the index finger reaches u = 130° but would pass through the
    cylinder to reach u = 60°."""
    from mansoc.domain.objects import Cylinder

    frame = Transform.from_xyz_rpy((-0.085, -0.135, 0.0), (90, 0, 90), degrees=True)
    cyl = Cylinder(0.0508)
    r = 0.0508 + 0.003

    def site(u_deg: float) -> np.ndarray:
        u = np.radians(u_deg)
        return np.array([r * np.cos(u), r * np.sin(u), 0.03])

    ok = hand.reach("index", frame, site(130), cyl)
    assert ok.reachable
    assert not ok.collides
    assert hand.link_clearance("index", frame, ok.joints, cyl) >= 0
    through = hand.reach("index", frame, site(60), cyl)
    assert hand.reach("index", frame, site(60)).reachable  # kinematically reachable...
    assert through.collides  # ...but only through the object
    assert not through.reachable
    assert through.index == 0.0


def test_reach_many_agrees_with_one_at_a_time(hand: Hand, workspace: WorkspaceModel) -> None:
    """The vectorised pass the Hand Prerogative scores its displacements with gives, point for
    point, what one target at a time gives: the stored seed, plain-float Newton steps
    (FingerModel.refine), the link clearance of that posture."""
    from mansoc.domain.objects import Cylinder

    rng = np.random.default_rng(3)
    cyl = Cylinder(0.0508)
    base = Transform.from_xyz_rpy((-0.085, -0.135, 0.0), (90, 0, 90), degrees=True)
    n = 200
    frames = [base.displaced(rng.normal(0, [0.01] * 3 + [0.1] * 3)) for _ in range(n)]
    u = np.radians(rng.uniform(40, 160, n))  # the index finger's side of the cylinder
    points = np.stack([0.0538 * np.cos(u), 0.0538 * np.sin(u), rng.uniform(0.0, 0.06, n)], 1)
    finger = hand.model.finger("index")
    many = hand.reach_many("index", frames, points, cyl)
    assert sum(r.reachable for r in many) >= 30
    assert sum(r.collides for r in many) >= 3
    for frame, p, r in zip(frames, points, many, strict=True):
        target = (frame @ finger.mount).inverse().apply(p)
        seed = workspace.seed(target)
        if seed is None:
            assert not r.reachable
            continue
        one = finger.model.refine(target, seed, tol=1e-7)
        index = float(finger.model.weighted_index(one.joints))
        kinematic = one.residual <= 1e-6 and index > 0
        collides = kinematic and hand.link_clearance("index", frame, one.joints, cyl) < 0
        assert r.collides == collides
        assert r.reachable == (kinematic and not collides)
        np.testing.assert_allclose(r.joints, one.joints, atol=1e-9)
        assert r.residual == pytest.approx(one.residual, abs=1e-9)
        if r.reachable:
            assert r.index == pytest.approx(index, rel=1e-9)
        else:
            assert r.index == 0.0


def test_finger_points_of_all_fingers_at_once(hand: Hand) -> None:
    frame = Transform.from_xyz_rpy([-0.085, -0.135, 0.0], [90, 0, 90], degrees=True)
    names = ["thumb", "index", "ring", "middle"]
    joints = np.radians([[5, 30, 40, 20], [-10, 50, 20, 60], [0, 10, 80, 30], [20, 0, 0, 0]])
    many = hand.finger_points_many(names, frame, joints)
    assert many.shape == (4, 5, 3)
    for name, th, pts in zip(names, joints, many, strict=True):
        spec = hand.model.finger(name)
        expected = (frame @ spec.mount).apply(spec.model.joint_points(th))
        np.testing.assert_allclose(pts, expected, atol=1e-15)
        np.testing.assert_allclose(hand.finger_points(name, frame, th), expected, atol=1e-15)
        np.testing.assert_allclose(pts[-1], (frame @ spec.mount).apply(spec.model.fk(th)))


def test_points_into_all_finger_frames_at_once(hand: Hand) -> None:
    frame = Transform.from_xyz_rpy([-0.085, -0.135, 0.0], [90, 0, 90], degrees=True)
    names = ["thumb", "index", "ring", "middle", "index"]
    points = np.array(
        [[0.05, 0.0, 0.01], [0.0, 0.05, 0.0], [-0.02, 0.03, 0.04], [0, 0, 0], [1, 2, 3]]
    )
    many = hand.to_fingers(names, frame, points)
    for name, p, q in zip(names, points, many, strict=True):
        np.testing.assert_allclose(q, hand.to_finger(name, frame, p), atol=1e-15)


@pytest.mark.parametrize(("u_deg", "v", "name"), [(90, 0.0, "middle"), (90, 0.06, "index")])
def test_approach_posture_stands_off_along_the_normal_clear_of_the_object(
    hand: Hand, u_deg: float, v: float, name: str
) -> None:
    """fig10's hand frame: the approach posture puts the tip a standoff out along the normal,
    with the whole finger at least the clearance off the object and the straight joint-space
    path from the open posture touching nothing."""
    from mansoc.domain.approach import OPEN_POSTURE, STANDOFFS, approach_posture
    from mansoc.domain.objects import Cylinder

    frame = Transform.from_xyz_rpy((-0.085, -0.135, 0.0), (90, 0, 90), degrees=True)
    surface = Cylinder(0.0508)
    f = surface.frame(np.radians([u_deg]), np.array([v]))
    site = f.p[0] - 0.003 * f.n[0]  # on the virtual object (normals point inward)
    r = hand.reach(name, frame, site, surface)
    assert r.reachable
    plan = approach_posture(hand, name, frame, r.joints, f.n[0], surface, clearance=0.003)
    assert plan is not None
    assert plan.standoff in STANDOFFS
    tip = hand.finger_points(name, frame, plan.posture)[-1]
    np.testing.assert_allclose(tip, site - plan.standoff * f.n[0], atol=1e-6)
    assert hand.link_clearance(name, frame, plan.posture, surface) >= 0.003
    for a in np.linspace(0, 1, 41):
        q = OPEN_POSTURE + a * (plan.posture - OPEN_POSTURE)
        pts = hand.finger_points(name, frame, q)
        assert surface.signed_distance(pts).min() > 0
