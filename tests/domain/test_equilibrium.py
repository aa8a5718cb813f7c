from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from mansoc.domain.equilibrium import (
    GripProgram,
    GripSolver,
    cone_ratio,
    cone_violation,
    joint_torques,
    scaled_wrench,
)
from mansoc.domain.grasp import GraspObject
from mansoc.domain.objects import Cylinder
from mansoc.domain.partition import holding_subsets, subset_holds, tilted_loads
from mansoc.domain.task import Task

R = 0.0508
CYL = GraspObject.with_friction(Cylinder(R), 0.5)
WEIGHT = scaled_wrench([0, 0, -0.5 * 9.81], [0, 0, 0], R)  # 0.5 kg along −z (the axis)


def test_antipodal_pair_squeezes_to_hold_a_weight_along_the_axis() -> None:
    """Friction must carry 4.905 N along z: each contact needs f_n ≥ 4.905 / (2 μ)."""
    cs = CYL.contacts([0.0, np.pi], [0.0, 0.0])
    eq = cs.equilibrium(WEIGHT, min_normal=1.0)
    assert eq.feasible
    np.testing.assert_allclose(cs.matrix @ eq.intensities.reshape(-1), -WEIGHT, atol=1e-9)
    assert eq.normal_forces == pytest.approx([4.905, 4.905], rel=1e-6)
    assert eq.forces[:, 2].sum() == pytest.approx(4.905)
    for i in range(2):
        assert cone_violation(eq.forces[i], cs.frame.n[i], 0.5) <= 1e-9


def test_min_grip_is_respected_without_load() -> None:
    cs = CYL.contacts(np.radians([0, 120, 240]), np.zeros(3))
    eq = cs.equilibrium(np.zeros(6), min_normal=2.0)
    assert eq.feasible
    assert np.all(eq.normal_forces >= 2.0 - 1e-9)
    np.testing.assert_allclose(eq.forces.sum(axis=0), 0.0, atol=1e-9)


def test_one_sided_grasp_is_not_in_force_closure() -> None:
    cs = CYL.contacts(np.radians([80, 90, 100]), np.zeros(3))  # all push toward −y
    eq = cs.equilibrium(WEIGHT, min_normal=1.0)
    assert not eq.feasible
    assert eq.message == "not in force closure for this load"
    assert eq.max_intensity == float("inf")
    np.testing.assert_array_equal(eq.intensities, np.zeros((3, 5)))
    np.testing.assert_array_equal(eq.forces, np.zeros((3, 3)))
    np.testing.assert_array_equal(eq.normal_forces, np.zeros(3))


def test_a_scaled_wrench_is_force_and_torque_over_the_scale() -> None:
    np.testing.assert_allclose(
        scaled_wrench([1.0, -2.0, 3.0], [0.3, -0.2, 0.07], 0.05), [1, -2, 3, 6, -4, 1.4]
    )


def test_results_and_programs_are_frozen_values_held_by_identity() -> None:
    cs = CYL.contacts(np.radians([0, 120, 240]), np.zeros(3))
    eq = cs.equilibrium(WEIGHT, min_normal=1.0)
    assert eq.feasible
    assert eq.message == "in equilibrium"
    program = GripProgram.build(cs.wrenches, cs.obj.contact_model.forces(cs.frame), cs.frame.n, 1.0)
    for value in (eq, program):
        with pytest.raises(dataclasses.FrozenInstanceError):
            value.forces = np.zeros(3)  # type: ignore[misc]
        assert {value: 1}[value] == 1  # hashed by identity: its arrays have no hash
    # No minimum grip unless asked: the normal-force rows' bounds are 0, or -min_normal.
    forces = cs.obj.contact_model.forces(cs.frame)
    np.testing.assert_array_equal(GripProgram.build(cs.wrenches, forces, cs.frame.n).b_ub[-3:], 0)
    np.testing.assert_array_equal(program.b_ub[-3:], -1.0)


@given(st.floats(-np.pi, np.pi), st.floats(0.0, 5.0))
def test_forces_stay_in_their_cones_and_balance(shift: float, grip: float) -> None:
    cs = CYL.contacts(np.radians([0, 90, 180, 270]) + shift, np.array([0.02, -0.02, 0.02, -0.02]))
    eq = cs.equilibrium(WEIGHT, min_normal=grip)
    assert eq.feasible
    np.testing.assert_allclose(cs.matrix @ eq.intensities.reshape(-1), -WEIGHT, atol=1e-8)
    for i in range(4):
        assert cone_violation(eq.forces[i], cs.frame.n[i], 0.5) <= 1e-8
        assert eq.normal_forces[i] >= grip - 1e-8


def test_joint_torques_are_jacobian_transpose() -> None:
    j = np.arange(12, dtype=float).reshape(3, 4)
    np.testing.assert_allclose(joint_torques(j, [1.0, 0.0, -1.0]), j.T @ [1.0, 0.0, -1.0])


def test_partition_of_a_four_finger_grasp() -> None:
    """Three fingers on one side (u ≈ 84–96°) and a thumb opposite: only the two spread fingers
    with the thumb meet robustness 0.3 (a torque about y needs the spread); the thumb can
    never be the one lifted."""
    cs = CYL.contacts(
        np.radians([84.14, 96.47, 84.14, -85.0]), np.array([0.0441, 0.0, -0.0441, 0.0])
    )
    task = Task.uniform(0.3)
    holds = holding_subsets(cs, task, WEIGHT, min_normal=1.0, tolerance=1e-9)
    assert {h.contacts for h in holds} == {(0, 2, 3)}
    assert holding_subsets(cs, task, WEIGHT, min_normal=1.0, tolerance=1e-9, without=[3]) == []
    assert subset_holds(cs, (0, 1, 2), task, WEIGHT, min_normal=1.0, tolerance=1e-9) is None


def _grip(cs: object, min_normal: float) -> GripSolver:
    from mansoc.domain.grasp import ContactSystem

    assert isinstance(cs, ContactSystem)
    return GripSolver(
        GripProgram.build(
            cs.wrenches, cs.obj.contact_model.forces(cs.frame), cs.frame.n, min_normal
        )
    )


def test_warm_started_grip_finds_the_one_shot_optimum_as_the_load_turns() -> None:
    cs = CYL.contacts(np.radians([0, 95, 180, 265]), np.array([0.02, -0.01, 0.02, -0.01]))
    grip = _grip(cs, 1.0)
    for angle in np.radians(np.arange(0, 360, 3)):
        load = scaled_wrench([4 * np.cos(angle), 4 * np.sin(angle), -2.0], [0, 0, 0], R)
        cold = cs.equilibrium(load, min_normal=1.0)
        warm = grip.solve(load)
        assert warm.feasible
        assert cold.feasible
        assert warm.max_intensity == pytest.approx(cold.max_intensity, rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(cs.matrix @ warm.intensities.reshape(-1), -load, atol=1e-9)
        assert np.all(warm.normal_forces >= 1.0 - 1e-9)
        assert np.all(warm.intensities <= warm.max_intensity + 1e-9)


def test_warm_started_grip_reports_an_impossible_load_and_recovers() -> None:
    cs = CYL.contacts(np.radians([0, 180]), np.zeros(2))
    grip = _grip(cs, 1.0)
    held = scaled_wrench([0, 0, -1.0], [0, 0, 0], R)  # friction holds it along the axis
    pulled = scaled_wrench([0, 0, 0], [0.1, 0, 0], R)  # no torque about the line x
    assert grip.solve(held).feasible
    bad = grip.solve(pulled)
    assert not bad.feasible
    assert bad.message == "not in force closure for this load"
    assert not cs.equilibrium(pulled, min_normal=1.0).feasible
    again = grip.solve(held)
    assert again.feasible
    assert again.max_intensity == pytest.approx(cs.equilibrium(held, 1.0).max_intensity)


_unit = st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 3).filter(
    lambda v: sum(x * x for x in v) > 1e-3
)


@given(st.tuples(*[st.floats(-5.0, 5.0, allow_nan=False)] * 3), _unit, st.floats(0.1, 2.0))
def test_cone_ratio_agrees_with_the_cone_violation(
    force: tuple[float, float, float], direction: tuple[float, float, float], mu: float
) -> None:
    # cone_violation is |f_t| − μ f_n: the ratio is |f_t| / (μ f_n) of the same force.
    normal = np.array(direction) / np.linalg.norm(direction)
    ratio = cone_ratio(force, normal.tolist(), mu)
    bound = mu * float(np.dot(force, normal))
    if bound <= 1e-12:
        assert np.isinf(ratio)
        return
    tangential = cone_violation(np.array(force), normal, mu) + bound
    assert ratio * bound == pytest.approx(tangential, rel=1e-9, abs=1e-12)


def test_cone_ratio_of_known_forces() -> None:
    assert cone_ratio([0.3, 0.0, 1.0], [0.0, 0.0, 1.0], 0.5) == pytest.approx(0.6)
    assert cone_ratio([1.0, 0.0, -1.0], [0.0, 0.0, 1.0], 0.5) == float("inf")  # pulls


@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(0.5, 20.0))
def test_tilted_loads_turn_the_load_by_the_tilt(x: float, y: float, z: float, tilt: float) -> None:
    load = np.array([x, y, z, 0.3, -0.2, 0.1])
    assume(np.linalg.norm(load[:3]) > 1e-3)
    out = tilted_loads(load, tilt)
    assert len(out) == 4
    f = load[:3] / np.linalg.norm(load[:3])
    for w in out:  # turned rigidly: sizes kept, the force turned by the tilt
        assert np.linalg.norm(w[:3]) == pytest.approx(np.linalg.norm(load[:3]), rel=1e-12)
        assert np.linalg.norm(w[3:]) == pytest.approx(np.linalg.norm(load[3:]), rel=1e-12)
        g = w[:3] / np.linalg.norm(w[:3])
        assert np.degrees(np.arccos(np.clip(f @ g, -1, 1))) == pytest.approx(tilt, abs=1e-6)
    # Each way about axes perpendicular to the force: the four average to cos(tilt) of it.
    np.testing.assert_allclose(
        sum(w[:3] for w in out) / 4, np.cos(np.radians(tilt)) * load[:3], atol=1e-12
    )
    assert tilted_loads(load, 0.0) == []
    assert tilted_loads(np.r_[0.0, 0.0, 0.0, load[3:]], tilt) == []  # no force, nothing to turn


def test_a_subset_that_balances_the_weight_in_one_direction_only_has_no_margin() -> None:
    """rotate.yaml's thumb-off subset at 93° of the turn: three fingers along a helix (u 33°,
    24°, 6°; heights +3, 0, −3 cm; μ 1; rotate's held grips: 1 N, 20 % of μ inside the cones)
    hold the weight, but tilted 2° no such grip forces exist; the same fingers in a triangle
    round the weight's line (the outer two at u 39°, the middle at 5°) hold it tilted 5°."""
    cyl = GraspObject.with_friction(Cylinder(R), 1.0)
    weight = scaled_wrench(0.5 * np.array([9.0958, 3.675, 0.0]), [0, 0, 0], R)
    task = Task.uniform(0.0)
    helix = cyl.contacts([0.58, 0.42, 0.10], [0.03, 0.0, -0.03])
    triangle = cyl.contacts([0.68, 0.08, 0.68], [0.03, 0.0, -0.03])
    kw = {"min_normal": 1.0, "tolerance": 1.0, "cone_margin": 0.2}
    assert subset_holds(helix, (0, 1, 2), task, weight, **kw) is not None
    assert subset_holds(helix, (0, 1, 2), task, weight, tilt_deg=2.0, **kw) is None
    held = subset_holds(triangle, (0, 1, 2), task, weight, tilt_deg=5.0, **kw)
    assert held is not None
    # The equilibrium reported is the load's own (not a tilted one's).
    np.testing.assert_allclose(
        triangle.matrix @ held.equilibrium.intensities.reshape(-1), -weight, atol=1e-9
    )


@pytest.mark.parametrize("push", [-3.0, 3.0])
def test_every_contact_keeps_its_minimum_grip_when_the_load_unloads_it(push: float) -> None:
    """A load along ±x unloads one of the contacts at u = 0 and u = 180°: the LP would let it
    go slack but for its minimum normal force — warm-started or one-shot, and with no
    minimum (the default) it does go below."""
    from mansoc.domain.equilibrium import equilibrium_forces

    cs = CYL.contacts(np.radians([0, 90, 180, 270]), np.array([0.01, -0.01, 0.01, -0.01]))
    forces = cs.obj.contact_model.forces(cs.frame)
    load = scaled_wrench([push, 0, 0], [0, 0, 0], R)
    one_shot = equilibrium_forces(cs.wrenches, forces, cs.frame.n, load, min_normal=2.0)
    warm = _grip(cs, 2.0).solve(load)
    for eq in (one_shot, warm):
        assert eq.feasible
        assert eq.normal_forces.min() >= 2.0 - 1e-9
        assert np.all(eq.intensities >= 0.0)
    assert warm.max_intensity == pytest.approx(one_shot.max_intensity, rel=1e-9)
    slack = equilibrium_forces(cs.wrenches, forces, cs.frame.n, load)
    assert slack.normal_forces.min() < 1.0
    assert slack.max_intensity < one_shot.max_intensity


def test_the_warm_started_solver_prints_nothing(capfd: pytest.CaptureFixture[str]) -> None:
    """HiGHS logs each solve to stdout unless told not to: a 1 kHz loop must not."""
    cs = CYL.contacts(np.radians([0, 120, 240]), np.zeros(3))
    grip = _grip(cs, 1.0)
    for angle in (0.0, 0.5, 1.0):
        grip.solve(scaled_wrench([np.cos(angle), np.sin(angle), -1.0], [0, 0, 0], R))
    out, err = capfd.readouterr()
    assert out == ""
    assert err == ""


def test_the_same_load_again_is_given_the_same_answer() -> None:
    """A hold asks for the same load at every step: the solver answers from its last solve."""
    cs = CYL.contacts(np.radians([0, 120, 240]), np.zeros(3))
    grip = _grip(cs, 1.0)
    first = grip.solve(WEIGHT)
    assert grip.solve(WEIGHT.copy()) is first
    other = grip.solve(scaled_wrench([0.5, 0, -4.9], [0, 0, 0], R))
    assert other is not first
    assert grip.solve(WEIGHT) is not first  # a new solve: only the last load is kept
    assert grip.solve(WEIGHT).max_intensity == pytest.approx(first.max_intensity, rel=1e-9)
