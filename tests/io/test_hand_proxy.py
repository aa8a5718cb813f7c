"""The hand proxy's finger controllers, stepped directly (unit level: no bus, no threads)."""

from __future__ import annotations

import numpy as np
import pytest

from mansoc.domain.geometry import Transform
from mansoc.domain.objects import Sphere
from mansoc.io.bus import BusConfig
from mansoc.io.proxies.base import CommandError
from mansoc.io.proxies.finger import FingerController, FingerTarget
from mansoc.io.proxies.hand import HandProxy

_POSE = {"position": [0.0, 0.0, 0.0], "quaternion_xyzw": [0.0, 0.0, 0.0, 1.0]}
_TRIANGLE = {"vertices": [[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]], "faces": [[0, 1, 2]]}


@pytest.fixture
def proxy() -> HandProxy:
    return HandProxy(BusConfig())


def run(f: FingerController, steps: int = 4000) -> None:
    n = 0
    while f.status == "moving" and n < steps:
        f.step(0.005)
        n += 1


def test_free_move_converges_to_the_commanded_site(proxy: HandProxy) -> None:
    f = proxy.fingers["middle"]
    goal = np.radians([5, 40, 60, 30])
    site = f.tip(goal)
    f.command(FingerTarget(site, np.array([1.0, 0, 0]), np.eye(3) * 200, None, False))
    run(f)
    assert f.status == "converged"
    assert np.linalg.norm(f.tip(f.theta) - site) < 5e-4
    assert bool(f.spec.model.within_limits(f.theta))


def test_guarded_move_stops_on_the_object_with_tension(proxy: HandProxy) -> None:
    f = proxy.fingers["index"]
    goal = np.radians([0, 40, 50, 40])
    tip = f.tip(goal)
    # A sphere whose surface lies 3 mm beyond the commanded site along the approach direction.
    approach = np.array([0.0, 0.0, 1.0])
    radius = 0.03
    centre_h = tip + (0.003 + radius) * approach
    proxy._object = (Sphere(radius), Transform.from_xyz_rpy(centre_h))
    f.command(
        FingerTarget(
            tip, np.array([1.0, 0, 0]), np.eye(3) * 200, approach, True, via=tip - 0.03 * approach
        )
    )
    run(f)
    assert f.status == "contact"
    assert f.contact == "tip"
    assert 0 < f.tension < 2.0
    # It stopped on the surface, about where the site's normal meets it.
    touch = f.tip(f.theta)
    assert abs(np.linalg.norm(touch - centre_h) - radius) < 1e-3
    assert np.linalg.norm(touch - (tip + 0.003 * approach)) < 3e-3


def test_proximal_contact_stiffens_the_proximal_joints_and_curls_the_distal(
    proxy: HandProxy,
) -> None:
    f = proxy.fingers["ring"]
    model = f.spec.model
    theta = model.joint_nominal.copy()
    pts = f.spec.mount.apply(model.joint_points(theta))
    mid = 0.5 * (pts[1] + pts[2])  # the middle of the proximal link
    h = 1e-6
    e1 = np.array([0.0, 1.0, 0.0, 0.0])
    up = (f.spec.mount.apply(model.joint_points(theta + h * e1))[2] - pts[2]) / h
    up /= np.linalg.norm(up)
    radius = 0.01
    proxy._object = (Sphere(radius), Transform.from_xyz_rpy(mid + (radius + 0.0015) * up))
    f.command(
        FingerTarget(f.tip(theta) + 0.05 * up, np.array([1.0, 0, 0]), np.eye(3) * 300, None, True)
    )
    seen_proximal = False
    held = None
    for _ in range(400):
        before = f.theta.copy()
        f.step(0.005)
        if f.contact == "proximal":
            if not seen_proximal:
                seen_proximal, held = True, before[:2].copy()
            else:
                np.testing.assert_allclose(f.theta[:2], held)  # proximal joints stiffened
        if f.status != "moving":
            break
    assert seen_proximal
    assert f.theta[2] + f.theta[3] > theta[2] + theta[3] + 0.05  # the distal joints curled


@pytest.mark.parametrize(
    ("command", "message"),
    [
        ({"op": "grasp", "fingers": [{"name": "index", "site": [0.15, 0.03, 0.05]}] * 2}, "twice"),
        ({"op": "grasp", "fingers": [{"name": "index", "site": [0.6, 0.0, 0.0]}]}, "workspace"),
        (
            {
                "op": "grasp",
                "fingers": [
                    {
                        "name": "index",
                        "site": [0.15, 0.0, 0.0],
                        "stiffness": [[1, 0, 0], [0, 1, 0], [0, 5, 1]],
                    }
                ],
            },
            "symmetric",
        ),
        (
            {
                "op": "object",
                "shape": "sphere",
                "radius": 0.05,
                "hand_frame": {"position": [0, 0, 0], "quaternion_xyzw": [0, 0, 1, 1]},
            },
            "unit quaternion",
        ),
        ({"op": "open", "timeout_s": 99}, "timeout_s"),
        ({"op": "object", "shape": "mesh", "hand_frame": _POSE}, "mesh: shape mesh needs"),
        (
            {
                "op": "object",
                "shape": "sphere",
                "radius": 0.05,
                "mesh": _TRIANGLE,
                "hand_frame": _POSE,
            },
            "mesh: a sphere has none",
        ),
        ({"op": "object", "shape": "sphere", "hand_frame": _POSE}, "radius: a sphere needs"),
        (
            {
                "op": "object",
                "shape": "mesh",
                "hand_frame": _POSE,
                "mesh": {**_TRIANGLE, "faces": [[0, 1, 3]]},
            },
            "mesh.faces must index",
        ),
        (
            {
                "op": "object",
                "shape": "mesh",
                "hand_frame": _POSE,
                "mesh": {**_TRIANGLE, "vertices": [[0, 0, 0], [1, 0, 0], [2, 0, 0]]},
            },
            "no area",
        ),
        ({"op": "squeeze"}, "unknown op"),
        ({"op": "preshape", "postures": {"index": [0, 0, 0, 2.0]}}, "joint limits"),
        ({"op": "preshape", "postures": {"pinky": [0, 0, 0, 0]}}, "unknown finger"),
        ({"op": "preshape", "postures": {"index": [0, 0, 0]}}, "postures.index"),
        ({"op": "preshape", "postures": []}, "postures: Input should be a valid dictionary"),
        ({"op": "grasp", "fingers": [{"name": "index", "site": [0.1, "a", 0]}]}, r"site\[1\]"),
        ({"op": "open", "timeout_s": True}, "timeout_s"),
        (
            {
                "op": "grasp",
                "fingers": [{"name": "index", "site": [0.15, 0.03, 0.05], "standoff": -0.01}],
            },
            "standoff",
        ),
    ],
)
def test_validation_names_the_problem(proxy: HandProxy, command: dict, message: str) -> None:
    with pytest.raises(CommandError, match=message):
        proxy.validate(command)


def test_preshape_moves_every_joint_together_along_the_straight_line(proxy: HandProxy) -> None:
    goal = np.radians([20.0, 30.0, 10.0, 60.0])
    command = proxy.validate({"op": "preshape", "postures": {"index": goal.tolist()}})
    f = proxy.fingers["index"]
    start = f.theta.copy()
    target = FingerTarget(
        f.tip(goal), np.array([1.0, 0, 0]), np.zeros((3, 3)), None, False, posture=goal
    )
    assert command["postures"]["index"] == pytest.approx(goal)
    f.command(target)
    for _ in range(3):
        f.step(0.005)
        # Each intermediate posture lies on the segment from start to goal.
        a = (f.theta - start) / (goal - start)
        np.testing.assert_allclose(a, a[0], atol=1e-12)
        assert 0 < a[0] < 1
    run(f)
    assert f.status == "converged"
    np.testing.assert_allclose(f.theta, goal, atol=1e-4)


def test_a_site_at_the_abduction_limit_is_reached_and_touched(proxy: HandProxy) -> None:
    """With the abduction at its limit the other joints make up the motion, and the creep goes
    on along what they can follow until the pad touches."""
    f = proxy.fingers["index"]
    model = f.spec.model
    goal = np.array([model.joint_max[0], np.radians(10), np.radians(40), np.radians(40)])
    tip = f.tip(goal)
    # Approach tilted sideways, into the abduction limit, toward a sphere beyond the site.
    side = f.spec.mount.apply_vector(np.array([0.0, 1.0, 0.0]))
    down = f.spec.mount.apply_vector(np.array([0.0, 0.0, 1.0]))
    approach = (down + 0.5 * side) / np.linalg.norm(down + 0.5 * side)
    radius = 0.03
    proxy._object = (Sphere(radius), Transform.from_xyz_rpy(tip + (0.002 + radius) * approach))
    f.theta = goal.copy()
    f.command(FingerTarget(tip, np.array([1.0, 0, 0]), np.eye(3) * 200, approach, True))
    run(f)
    assert (f.status, f.contact) == ("contact", "tip")
    assert f.theta[0] == pytest.approx(model.joint_max[0])


def test_a_faster_time_scale_takes_the_same_steps_in_fewer_periods() -> None:
    """``time_scale``: each wall period the controller takes the ordinary steps the simulated
    time owes (K of them at K), so the finger ends exactly where the real-time move does, in
    1/K of the wall periods."""
    goal = np.radians([5, 40, 60, 30])

    def periods(scale: float) -> tuple[np.ndarray, int]:
        f = HandProxy(BusConfig(), time_scale=scale).fingers["middle"]
        f.command(FingerTarget(f.tip(goal), np.array([1.0, 0, 0]), np.eye(3) * 200, None, False))
        n = 0
        while f.status == "moving" and n < 4000:
            f.tick(0.005)
            n += 1
        assert f.status == "converged"
        return f.theta, n

    stepped = HandProxy(BusConfig()).fingers["middle"]
    stepped.command(
        FingerTarget(stepped.tip(goal), np.array([1.0, 0, 0]), np.eye(3) * 200, None, False)
    )
    run(stepped)
    real, n_real = periods(1.0)
    fast, n_fast = periods(4.0)
    np.testing.assert_array_equal(real, stepped.theta)
    np.testing.assert_array_equal(fast, stepped.theta)
    assert n_real > 8
    assert n_fast == -(-n_real // 4)  # the last period may owe more steps than the move needs


def test_a_mesh_object_is_the_mesh_and_guards_the_moves(
    proxy: HandProxy, cache_dir: object
) -> None:
    """``shape: mesh`` carries the surface itself; the proxy guards the fingers against it by
    the planner's clearance grid: a box's face is where the box's closed form has it, a point
    1 cm off it 1 cm away (to the grid's 3 mm spacing), the inside at least the grid's band."""
    import trimesh

    box = trimesh.creation.box((0.08, 0.06, 0.05))
    cmd = {
        "op": "object",
        "shape": "mesh",
        "mesh": {"vertices": box.vertices.tolist(), "faces": box.faces.tolist()},
        "hand_frame": _POSE,
    }
    assert proxy.execute(proxy.validate(cmd)) == {"object": "mesh"}
    surface, _ = proxy._object  # type: ignore[misc]
    d = surface.signed_distance(np.array([[0.05, 0.0, 0.0], [0.0, 0.0, 0.0], [0.04, 0.0, 0.0]]))
    assert d[0] == pytest.approx(0.01, abs=1e-3)
    assert d[1] <= -0.01 + 1e-12
    assert abs(d[2]) < 1e-12
