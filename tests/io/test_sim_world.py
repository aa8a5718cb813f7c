"""The MuJoCo scene: its fingers are the domain's fingers, and the hold grasp the planner makes
holds the object under gravity with the grip forces the Equilibrium Prerogative planned."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mansoc import experiment
from mansoc.config import hand_model_path, load_hand_model
from mansoc.domain.geometry import Transform
from mansoc.io.proxies.sim.mjcf import SimObject
from mansoc.io.proxies.sim.world import SimTarget, SimWorld
from mansoc.io.replay import read_run
from tests.conftest import CONFIGS

pytestmark = pytest.mark.usefixtures("workspace")

HAND = load_hand_model(hand_model_path("utah_mit"))
FRAME = Transform.from_xyz_rpy((-0.12, -0.08, 0.0), (90, 0, 90), degrees=True)


@given(st.lists(st.floats(0.0, 1.0), min_size=16, max_size=16))
def test_fingertips_are_where_the_domain_puts_them(fractions: list[float]) -> None:
    postures = {}
    for i, spec in enumerate(HAND.fingers):
        m = spec.model
        postures[spec.name] = m.joint_min + np.array(fractions[4 * i : 4 * i + 4]) * (
            m.joint_max - m.joint_min
        )
    world = SimWorld(HAND, SimObject("cylinder", 0.0508), FRAME, postures=postures)
    for f in world.sensed()["fingers"]:
        spec = HAND.finger(f["name"])
        expected = spec.mount.apply(spec.model.fk(postures[f["name"]]))
        np.testing.assert_allclose(f["tip"], expected, atol=1e-9)
        np.testing.assert_allclose(f["joints"], postures[f["name"]], atol=1e-12)


@pytest.fixture(scope="module")
def hold_plan(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    exp = experiment.load(CONFIGS / "hold.yaml", progress=False)
    out = tmp_path_factory.mktemp("hold")
    r = experiment.run(exp, out, experiment.RunOptions(hardware="none", figure=False))
    eq = read_run(Path(r.mcap)).last("equilibrium")
    assert eq is not None
    return {"summary": r.summary, "equilibrium": eq, "exp": exp}


def _held(hold_plan: dict[str, object], mu: float = 0.5) -> SimWorld:
    """The scene with hold's grasp closed on the object and the fixture let go."""
    summary: dict = hold_plan["summary"]  # type: ignore[assignment]
    eq: dict = hold_plan["equilibrium"]  # type: ignore[assignment]
    hf = summary["hand_frame"]
    t_o_h = Transform.from_quaternion(hf["quaternion_xyzw"], hf["position"])
    postures = {f["name"]: np.array(f["joints"]) for f in summary["fingers"]}
    world = SimWorld(
        HAND, SimObject("cylinder", 0.0508, mass=0.5, friction=mu), t_o_h, postures=postures
    )
    forces = {c["name"]: np.array(c["force"]) for c in eq["contacts"]}
    by_finger = {c["finger"]: c["name"] for c in summary["contacts"]}
    for name, contact in by_finger.items():
        spec = HAND.finger(name)
        site = t_o_h.apply(spec.mount.apply(spec.model.fk(postures[name])))
        world.command(
            name, SimTarget(site=site, stiffness=200.0 * np.eye(3), force=forces[contact])
        )
    world.advance(300)  # 0.3 s: the grip closes while the fixture holds the object
    assert all(f["contact"] == "tip" for f in world.sensed()["fingers"])
    world.release()
    return world


def test_the_hold_grasp_holds_for_ten_seconds(hold_plan: dict[str, object]) -> None:
    mu = 0.5
    world = _held(hold_plan, mu)
    start = world.object_pose()
    heights = []
    for _ in range(100):  # 10 s of simulated time
        world.advance(100)
        heights.append(world.object_pose().translation[2] - start.translation[2])
    end = world.object_pose()
    drift = float(np.linalg.norm(end.translation - start.translation))
    cos = (np.trace(end.rotation @ start.rotation.T) - 1) / 2
    angle = float(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    assert drift < 1e-3, drift
    assert angle < 1.0, angle
    assert min(heights) > -1e-3
    sensed = world.sensed()
    total = np.zeros(3)
    for f in sensed["fingers"]:
        touch = f["touch"]
        assert touch is not None, f["name"]
        force, normal = np.array(touch["force"]), np.array(touch["normal"])
        fn = float(force @ normal)
        ft = float(np.linalg.norm(force - fn * normal))
        assert fn > 0
        assert ft <= mu * fn * (1 + 1e-6) + 1e-9  # every sensed force inside its cone
        total += force
    # The fingers carry the weight: their forces on the object balance gravity.
    np.testing.assert_allclose(total, [0.0, 0.0, 0.5 * 9.81], atol=0.05)


def test_the_palm_carries_the_held_object(hold_plan: dict[str, object]) -> None:
    """The arm lifts the hand 3 cm and turns it 10° about the world's vertical: the fingers'
    commands go with the palm, and the object with them, where it was in the hand."""
    world = _held(hold_plan)
    world.advance(200)
    palm0, obj0 = world.t_o_h, world.object_pose()
    in_hand0 = palm0.inverse() @ obj0
    goal = Transform.from_xyz_rpy((0.0, 0.0, 0.03), (0, 0, 10), degrees=True) @ palm0
    world.move_palm(goal)
    speeds = []
    last = palm0.translation
    for _ in range(120):  # 1.2 s: the move takes ~0.4 s at the palm's top speed
        world.advance(10)
        speeds.append(float(np.linalg.norm(world.t_o_h.translation - last)) / 0.01)
        last = world.t_o_h.translation
    assert not world.palm_moving
    assert world.t_o_h.is_close(goal, atol=1e-9)
    assert max(speeds) <= 0.1 + 1e-6  # m/s, the palm's top speed: no teleport
    in_hand = world.t_o_h.inverse() @ world.object_pose()
    slip = float(np.linalg.norm(in_hand.translation - in_hand0.translation))
    cos = (np.trace(in_hand.rotation @ in_hand0.rotation.T) - 1) / 2
    assert slip < 1e-3, slip
    assert float(np.degrees(np.arccos(np.clip(cos, -1, 1)))) < 1.0
    rise = world.object_pose().translation[2] - obj0.translation[2]
    assert rise == pytest.approx(0.03, abs=1e-3)
    palm = world.sensed()["palm_pose"]  # the palm as simulated: on the arm's weld
    np.testing.assert_allclose(palm["position"], goal.translation, atol=2e-4)
    # The fingertips the hand senses, in its own frame, are where they were.
    assert all(f["contact"] == "tip" for f in world.sensed()["fingers"])


def test_sensed_contact_forces_are_mujocos(hold_plan: dict[str, object]) -> None:
    """The contact list is read in one pass for the controllers and the state (the constraint
    forces of the elliptic cones): each touch's force is what mj_contactForce gives, into the
    object, bit for bit."""
    import mujoco

    world = _held(hold_plan)
    world.advance(7)
    d, obj = world.data, world.model.geom("object").id
    expected = {}
    wrench = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        if obj not in (c.geom1, c.geom2):
            continue
        mujoco.mj_contactForce(world.model, d, i, wrench)
        frame = np.asarray(c.frame).reshape(3, 3)
        sign = 1.0 if c.geom2 == obj else -1.0
        finger = world.model.geom(c.geom1 if c.geom2 == obj else c.geom2).name.split("_")[0]
        expected[finger] = sign * (frame.T @ wrench[:3])
    sensed = {f["name"]: f["touch"] for f in world.sensed()["fingers"]}
    assert set(expected) == {n for n, t in sensed.items() if t is not None} != set()
    for name, force in expected.items():
        assert sensed[name]["force"] == force.tolist(), name


def test_a_command_is_sensed_before_the_next_step(hold_plan: dict[str, object]) -> None:
    """The state sample is kept per step and per command: a finger told to move between two
    steps is reported moving at once (not the sample taken before the command)."""
    world = _held(hold_plan)
    world.advance(2)
    before = {f["name"]: f["status"] for f in world.sensed()["fingers"]}
    name = next(iter(before))
    world.command(name, SimTarget(posture=HAND.finger(name).model.joint_nominal))
    after = {f["name"]: f["status"] for f in world.sensed()["fingers"]}
    assert after[name] == "moving"
    assert before[name] != "moving"
    world.give_up(name)
    assert {f["name"]: f["status"] for f in world.sensed()["fingers"]}[name] == "timeout"


@given(
    st.lists(st.floats(-1.0, 1.0), min_size=48, max_size=48),
    st.lists(st.floats(-1.0, 1.0), min_size=16, max_size=16),
    st.integers(0, 4),
)
def test_tendon_least_squares_is_lstsq(a: list[float], b: list[float], rank_cut: int) -> None:
    """The batched tendon estimate equals numpy's lstsq, rank-deficient Jacobians included."""
    from mansoc.io.proxies.sim.world import _least_squares

    jac = np.array(a).reshape(4, 4, 3)
    if rank_cut < 4:
        jac[rank_cut, :, 2] = jac[rank_cut, :, 1]  # two equal columns: a singular posture
    rhs = np.array(b).reshape(4, 4, 1)
    expected = np.array([np.linalg.lstsq(jac[i], rhs[i, :, 0], rcond=None)[0] for i in range(4)])
    np.testing.assert_allclose(_least_squares(jac, rhs), expected, atol=1e-7)
