"""The Object Prerogative's gradient under the paper's formula: analytic, checked against
central differences (the distance error's: tests/domain/test_wrench_set.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mansoc.domain.conditioning import error_gradient, error_gradient_fd, hand_displacements
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import GraspObject
from mansoc.domain.objects import Cylinder, Sphere
from mansoc.domain.task import Task, evaluate_task

angles = st.lists(st.floats(-math.pi, math.pi), min_size=2, max_size=6)


@settings(max_examples=150, deadline=None)
@given(
    u=angles,
    data=st.data(),
    friction=st.floats(0.1, 1.0),
    sphere=st.booleans(),
    robustness=st.lists(st.floats(0, 1), min_size=6, max_size=6),
    load=st.lists(st.floats(-1, 1), min_size=6, max_size=6),
)
def test_analytic_gradient_matches_central_differences(
    u: list[float],
    data: st.DataObject,
    friction: float,
    sphere: bool,
    robustness: list[float],
    load: list[float],
) -> None:
    k = len(u)
    surface = Sphere(0.05) if sphere else Cylinder(0.0508)
    span = 1.2 if sphere else 0.05
    v = data.draw(st.lists(st.floats(-span, span), min_size=k, max_size=k))
    cs = GraspObject.with_friction(surface, friction).contacts(np.array(u), np.array(v))
    task = Task(np.array(robustness), np.array(load), "paper")
    # Where the rank can change under a small move (antipodal pairs, a sphere's forces all
    # through its centre) the error is not differentiable: the analytic gradient keeps the rank,
    # a central difference jumps. Compare where the basis is smooth: full rank, distinct values.
    sv = np.linalg.svd(cs.matrix, compute_uv=False)
    assume(sv.size == 6 and sv[-1] > 1e-3 * sv[0])
    assume(np.min(np.diff(sv[::-1] ** 2)) > 1e-6 * sv[0] ** 2)
    free = [True] * (k - 1) + [False]  # a fixed contact has no gradient
    analytic = error_gradient(cs, task, free)
    numeric = error_gradient_fd(cs, task, free)
    assert np.all(np.isfinite(analytic))
    np.testing.assert_array_equal(analytic[-1], 0.0)
    scale = max(1.0, float(np.abs(numeric).max()))
    w = cs.wrenches
    derivs = cs.wrench_derivatives
    base = evaluate_task(w, task).error
    for i in range(k - 1):
        for j in range(2):
            if abs(analytic[i, j] - numeric[i, j]) <= 1e-5 * scale:
                continue
            # A central difference straddling a kink of the max/min terms averages the two
            # sides; the analytic value is the derivative on the side of the current active set.
            h = 1e-8
            moved = w.copy()
            moved[i] += h * derivs[j][i]
            forward = (evaluate_task(moved, task).error - base) / h
            moved[i] -= 2 * h * derivs[j][i]
            backward = (base - evaluate_task(moved, task).error) / h
            assert min(abs(analytic[i, j] - forward), abs(analytic[i, j] - backward)) <= 1e-4 * (
                scale
            ), (i, j, analytic[i, j], numeric[i, j], forward, backward)


def test_known_gradient_two_antipodal_contacts() -> None:
    """Two antipodal contacts on the cylinder's equator, robustness in torque about z: turning
    both the same way about the axis changes nothing, so the two u-components are equal and
    opposite-signed moves cancel; the analytic and numeric values agree to 1e-7."""
    obj = GraspObject.with_friction(Cylinder(0.0508), 0.5)
    cs = obj.contacts(np.radians([10.0, 190.0]), np.array([0.0, 0.0]))
    task = Task(np.array([1.0, 1.0, 0, 0, 0, 0.5]), np.zeros(6), "paper")
    g = error_gradient(cs, task, [True, True])
    np.testing.assert_allclose(g, error_gradient_fd(cs, task, [True, True]), atol=1e-7)
    np.testing.assert_allclose(g[0, 0], g[1, 0], atol=1e-9)  # symmetric about the axis


def test_a_kink_within_the_central_difference_step() -> None:
    """Found by hypothesis: a kink of the capability lies within 1e-6 of these sites, so the
    central difference averages two slopes; the analytic gradient is the slope at the sites
    (one-sided differences at 1e-8 agree with it on both sides)."""
    u = [0.0, 2.037802227656882, 0.0, -0.14937169812402384, -0.17604079940507722]
    v = [0.0, 0.04747272829740759, 0.028965394451831217, 0.019974991685498183, -0.0026144]
    cs = GraspObject.with_friction(Cylinder(0.0508), 0.5630738630037235).contacts(
        np.array(u), np.array(v)
    )
    task = Task(np.zeros(6), np.array([0, 0, 0, 1.0, 0, 0]), "paper")
    g = error_gradient(cs, task, [True] * 4 + [False])
    w, (_, dwv) = cs.wrenches, cs.wrench_derivatives
    base = evaluate_task(w, task).error
    for i in (2, 3):
        for sign in (1.0, -1.0):
            moved = w.copy()
            moved[i] += sign * 1e-8 * dwv[i]
            slope = sign * (evaluate_task(moved, task).error - base) / 1e-8
            assert abs(slope - g[i, 1]) < 1e-5
    assert abs(error_gradient_fd(cs, task, [True] * 4 + [False])[3, 1] - g[3, 1]) > 0.1


@given(
    st.tuples(*[st.floats(-3.0, 3.0)] * 3),
    st.tuples(*[st.floats(-1.0, 1.0)] * 3),
    st.floats(1e-4, 0.01),
    st.floats(1e-3, 0.1),
)
def test_virtual_displacements_are_the_twelve_twists(
    rpy: tuple[float, float, float], xyz: tuple[float, float, float], step: float, angle: float
) -> None:
    frame = Transform.from_xyz_rpy(xyz, rpy)
    moves = hand_displacements(frame, step, angle)
    assert [label for label, _ in moves] == [
        f"{s}{a}" for a in ("x", "y", "z", "rx", "ry", "rz") for s in "+-"
    ]
    for n, (_, moved) in enumerate(moves):
        twist = np.zeros(6)
        twist[n // 2] = (step if n < 6 else angle) * (1 if n % 2 == 0 else -1)
        # The closed-form axis rotations against scipy's rotation vector, about the hand origin.
        expected = Transform(
            Rotation.from_rotvec(twist[3:]).as_matrix() @ frame.rotation,
            frame.translation + twist[:3],
        )
        assert moved.is_close(expected, atol=1e-12)


def test_compliance_scales_each_fingered_contact_by_its_velocity_ellipsoid() -> None:
    from mansoc.domain.compliance import compliance_errors
    from mansoc.domain.task import task_errors

    cs = GraspObject.with_friction(Cylinder(0.05), 0.5).contacts(
        np.radians([0.0, 120.0, 240.0]), np.zeros(3)
    )
    task = Task.uniform(1.0)
    # System 0: no fingers (full capability). System 1: contact 2 by a finger whose J Jᵀ is
    # r² I (an isotropic ellipsoid of radius r) with W / reach = f: its columns scale by f r.
    r, f = 0.3, 0.5
    errors = compliance_errors(
        cs,
        task,
        2,
        np.array([1], dtype=np.intp),
        np.array([2], dtype=np.intp),
        (r**2 * np.eye(3))[None],
        np.array([f]),
    )
    scaled = cs.wrenches.copy()
    scaled[2] *= f * r
    expected = task_errors(np.stack([cs.wrenches, scaled]), task)
    np.testing.assert_allclose(errors, expected, rtol=1e-12)
    assert errors[0] == pytest.approx(cs.evaluate(task).error, abs=1e-12)
