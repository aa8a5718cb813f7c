"""The Object Prerogative: the paper's error's gradient, analytic, checked against central
differences (the distance error's: tests/domain/test_wrench_set.py), and the descents."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mansoc.domain import conditioning, kernels
from mansoc.domain.conditioning import (
    error_gradient,
    error_gradient_fd,
    hand_displacements,
    migrate,
    task_report,
)
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem, GraspObject
from mansoc.domain.nearest import MET
from mansoc.domain.objects import Cylinder, Sphere
from mansoc.domain.task import Task, evaluate_task

angles = st.lists(st.floats(-math.pi, math.pi), min_size=2, max_size=6)


def _grasp(u: list[float], data: st.DataObject, friction: float, sphere: bool) -> ContactSystem:
    """Contacts at angles ``u`` on a sphere or the cylinder, their ``v`` drawn."""
    surface = Sphere(0.05) if sphere else Cylinder(0.0508)
    span = 1.2 if sphere else 0.05
    v = data.draw(st.lists(st.floats(-span, span), min_size=len(u), max_size=len(u)))
    return GraspObject.with_friction(surface, friction).contacts(np.array(u), np.array(v))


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
    cs = _grasp(u, data, friction, sphere)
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


# The Object Prerogative's descents (mansoc.domain.conditioning.migrate).

FIG10_SITES = (np.radians([90.0, 90.0, 90.0, -90.0]), np.array([0.03, 0.0, -0.03, 0.0]))
CYLINDER = GraspObject.with_friction(Cylinder(0.0508), 0.5)


@settings(max_examples=60, deadline=None)
@given(
    u=angles,
    data=st.data(),
    friction=st.floats(0.0, 1.2),
    sphere=st.booleans(),
    robustness=st.lists(st.floats(0, 2), min_size=6, max_size=6),
    load=st.lists(st.floats(-2, 2), min_size=6, max_size=6),
)
def test_the_gauss_newton_step_descends_and_its_kernel_is_the_definition(
    u: list[float],
    data: st.DataObject,
    friction: float,
    sphere: bool,
    robustness: list[float],
    load: list[float],
) -> None:
    """The step is the unmet requirements' minimum-norm least-squares solution (so a descent
    direction: ``g · Δs ≤ 0``); its gradient is the envelope theorem's over every requirement;
    the compiled step from the sites is the numpy definition's."""
    k = len(u)
    # A cone a hair wide (μ ≲ 1e-6) has edges parallel to within the faces' tie tolerance:
    # which face a residual exposes is round-off there, in either implementation (hypothesis
    # found μ = 1e-9, a step of 5e7 m read apart by 17 %).
    assume(friction == 0.0 or friction > 1e-6)
    cs = _grasp(u, data, friction, sphere)
    task = Task(np.array(robustness), np.array(load))
    assume(task.requirements().shape[0] > 0)
    free = data.draw(st.lists(st.booleans(), min_size=k, max_size=k))
    metric = conditioning._arc_metric(cs)
    with kernels.using(False):
        step, grad, d2 = conditioning._gauss_newton(cs, task, free, metric)
        envelope = error_gradient(cs, task, free)
    with kernels.using(True):
        fast_step, fast_grad, fast_d2 = conditioning._gauss_newton(cs, task, free, metric)
    np.testing.assert_array_equal(fast_d2, d2)
    scale = max(1.0, float(np.abs(grad).max()))
    np.testing.assert_allclose(grad, envelope, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(fast_grad, grad, rtol=0, atol=1e-9 * scale)
    assert np.all(step[~np.array(free)] == 0.0)
    along = grad / metric  # per metre of travel, as the step
    size = max(1.0, float(np.abs(along).max())) * max(1e-3, float(np.abs(step).max()))
    assert float(np.sum(along * step)) <= 1e-9 * size
    # The pseudo-inverse's cut makes the step discontinuous where an eigenvalue sits at it:
    # compare where the normal matrix is well away from the cut.
    jac, _res, dist, _grad = conditioning.distance_residuals(cs, task, free)
    live = np.repeat(dist > MET**2, 6)
    a = (jac / metric[None, None]).reshape(-1, 2 * k)[live]
    vals = np.linalg.eigvalsh(a.T @ a) if a.size else np.zeros(0)
    top = float(vals[-1]) if vals.size else 0.0
    assume(top > 0 and np.all(np.abs(vals - conditioning.GN_CUTOFF * top) > 1e-3 * vals + 1e-30))
    assume(np.all((vals <= conditioning.GN_CUTOFF * top) | (vals > 1e-6 * top)))
    size = max(1e-3, float(np.abs(step).max()))
    np.testing.assert_allclose(fast_step, step, rtol=0, atol=1e-6 * size)


def test_gauss_newton_solves_fig10s_object_problem_where_steepest_descent_crawls() -> None:
    """Fig. 10's four contacts, free, no reach: the residuals are nearly linear in the two
    fingers' heights, so Gauss–Newton meets the task (error 0 to round-off) within two steps,
    each at most TRUST_LIMIT object steps long; steepest descent, its steps at most the object
    step, is still above 0.1 after five."""
    cs = CYLINDER.contacts(*FIG10_SITES)
    task = Task.uniform(1.0)
    free = [True] * 4
    start = task_report(cs, task).error
    assert start == pytest.approx(0.914, abs=1e-3)
    at, steps = cs, 0
    while task_report(at, task).error > 1e-12:
        step = migrate(at, task, free, max_step=0.004)
        assert step.improved
        assert 0 < step.step <= conditioning.TRUST_LIMIT * 0.004 * (1 + 1e-9)
        at, steps = step.contacts, steps + 1
        assert steps <= 2
    slow = cs
    for _ in range(5):
        step = migrate(slow, task, free, max_step=0.004, descent="steepest")
        assert step.improved
        assert step.step <= 0.004
        slow = step.contacts
    assert task_report(slow, task).error > 0.1


def test_the_papers_error_is_descended_by_steepest_descent_whatever_the_option() -> None:
    cs = CYLINDER.contacts(np.radians([0.0, 150.0]), np.zeros(2))
    task = Task.uniform(1.0, error="paper")
    a = migrate(cs, task, [False, True], max_step=0.004)
    b = migrate(cs, task, [False, True], max_step=0.004, descent="steepest")
    assert a.improved
    assert a.step == b.step <= 0.004
    np.testing.assert_array_equal(a.contacts.u, b.contacts.u)


def test_a_refused_gauss_newton_step_is_shortened_and_reported_limited() -> None:
    """The accept check (a finger's reach) refuses any site moved more than 5 mm: the step is
    halved until it is accepted, and the migration says it was limited."""
    cs = CYLINDER.contacts(*FIG10_SITES)
    task = Task.uniform(1.0)
    start_p = np.asarray(cs.frame.p)

    def near(candidate: object) -> bool:
        moved = np.asarray(candidate.frame.p) - start_p  # type: ignore[attr-defined]
        return bool(np.linalg.norm(moved, axis=1).max() <= 0.005)

    step = migrate(cs, task, [True] * 4, max_step=0.004, accept=near)
    assert step.improved
    assert step.limited
    assert step.step <= 0.005
    assert step.error < task_report(cs, task).error
