"""The distance error and the task scale: known values, the QP definition, the gradient."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mansoc.domain import kernels, wrench_set
from mansoc.domain.grasp import ContactSystem, GraspObject
from mansoc.domain.nearest import MET
from mansoc.domain.objects import Cylinder, Sphere
from mansoc.domain.task import Task
from mansoc.domain.wrench_set import (
    Closest,
    _feasible,
    _kkt_step,
    _most_improving,
    _polish,
    closest_points,
    closest_points_qp,
    distance_gradient,
    task_scale,
)

CYLINDER = GraspObject.with_friction(Cylinder(0.0508), 0.5)
UNIT = Task.uniform(1.0)


def _system(u_deg: list[float], v: list[float] | None = None) -> ContactSystem:
    return CYLINDER.contacts(np.radians(u_deg), np.zeros(len(u_deg)) if v is None else v)


@pytest.mark.parametrize("compiled", [True, False])
def test_known_values(compiled: bool) -> None:
    """docs/conventions.md, Task error: antipodal pair 2.0 and k* 0; three at 120° 0.1359 and k* 0.75 (about x
    the one-sided capability is only 0.866); one contact at +y under a load −y 9.6667."""
    with kernels.using(compiled):
        pair = _system([0, 180])
        assert pair.evaluate(UNIT).rank == 5
        assert pair.evaluate(UNIT).error == pytest.approx(2.0, abs=1e-12)
        assert pair.task_scale(UNIT) == pytest.approx(0.0, abs=1e-9)
        triple = _system([0, 120, 240])
        assert triple.evaluate(UNIT).rank == 6
        assert triple.evaluate(UNIT).error == pytest.approx(0.1358983849, abs=1e-9)
        assert triple.task_scale(UNIT) == pytest.approx(0.75, abs=1e-9)
        single = _system([90])
        load = Task.uniform(1.0, (0, -1, 0, 0, 0, 0))
        assert single.evaluate(load).error == pytest.approx(29 / 3, abs=1e-12)


def test_triple_closest_point_about_x() -> None:
    """The triple's +τx requirement is cut to 0.866 (τx = 0.5 R · √3 / ρ summed one-sidedly):
    its closest point lies on the same axis."""
    ev = _system([0, 120, 240]).evaluate(UNIT)
    assert ev.closest is not None
    tx = list(UNIT.requirement_labels()).index("+tx")
    np.testing.assert_allclose(ev.closest[tx], [0, 0, 0, math.sqrt(3) / 2, 0, 0], atol=1e-12)


def test_inside_the_set_is_zero_and_scale_above_one() -> None:
    """Six contacts in two rings hold unit robustness: error 0 to round-off, k* ≥ 1."""
    cs = _system([0, 120, 240, 60, 180, 300], [0.04, 0.04, 0.04, -0.04, -0.04, -0.04])
    assert cs.evaluate(UNIT).error <= 1e-20
    assert cs.task_scale(UNIT) >= 1.0


def test_the_paper_formula_is_lenient() -> None:
    """fig10's grasp as the paper's formula leaves it: it scores 0, but no contact forces can
    apply a unit torque about y (k* = 0.896); the distance error says so."""
    cs = _system([90, 90, 90, -90], [0.091, 0.0, -0.091, 0.0])
    assert cs.evaluate(Task.uniform(1.0, error="paper")).error <= 1e-20
    assert cs.evaluate(UNIT).error == pytest.approx(0.0120794, abs=1e-6)
    assert cs.task_scale(UNIT) == pytest.approx(0.8956693, abs=1e-6)


sites = st.integers(1, 5)


def _random_system(data: st.DataObject, sphere: bool) -> tuple[ContactSystem, Task]:
    k = data.draw(sites)
    span = 1.3 if sphere else 0.06
    u = data.draw(st.lists(st.floats(-math.pi, math.pi), min_size=k, max_size=k))
    v = data.draw(st.lists(st.floats(-span, span), min_size=k, max_size=k))
    friction = data.draw(st.floats(0.0, 1.2))
    obj = GraspObject.with_friction(Sphere(0.05) if sphere else Cylinder(0.0508), friction)
    robustness = data.draw(st.lists(st.floats(0, 2), min_size=6, max_size=6))
    load = data.draw(st.lists(st.floats(-2, 2), min_size=6, max_size=6))
    return obj.contacts(np.array(u), np.array(v)), Task(np.array(robustness), np.array(load))


def _apart(cs: ContactSystem, least: float = 1e-3) -> bool:
    """Whether every two contacts are ``least`` (m) apart. Contacts closer than a fingertip's
    width make W's columns parallel to within ~1e-5: HiGHS's QP (the definition) and the
    zero test of the error then resolve no better than ~1e-8 (found with 2,500 examples)."""
    p = np.asarray(cs.frame.p).reshape(-1, 3)
    if len(p) < 2:
        return True
    gaps = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
    return bool(gaps[np.triu_indices(len(p), 1)].min() >= least)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), sphere=st.booleans())
def test_fast_path_equals_the_qp_definition(data: st.DataObject, sphere: bool) -> None:
    cs, task = _random_system(data, sphere)
    assume(_apart(cs))
    friction = float(getattr(cs.obj.contact_model, "friction", 0.0))
    reqs = task.requirements()
    assume(reqs.shape[0] > 0)
    try:
        definition = closest_points_qp(cs.wrenches, reqs)
    except RuntimeError:
        # HiGHS's QP cycles on some degenerate sphere systems (known, open): no definition.
        assume(False)
    for compiled in (True, False):
        with kernels.using(compiled):
            fast = closest_points(cs.wrenches, reqs)
        # Never worse than the definition (its point is feasible, checked below), and held to
        # it within 1e-10 both ways (docs/conventions.md, Task error) — except where friction below 1e-3 makes
        # each contact's columns parallel to within it: HiGHS's QP then stops up to ~1e-7 short
        # of the optimum (the fast path's feasible point proves it) whatever its tolerances.
        assert np.all(fast.distances2 <= definition.distances2 + 1e-10)
        assert np.all(definition.weights >= 0)
        assert np.all(definition.weights.sum(axis=2) <= 1 + 1e-15)
        if friction == 0.0 or friction >= 1e-3:
            np.testing.assert_allclose(fast.distances2, definition.distances2, rtol=0, atol=1e-10)
            # The closest point is unique: |p − p*|² is at most the distances' difference.
            np.testing.assert_allclose(fast.points, definition.points, atol=1e-5)
        # The weights are a feasible representation of the closest point.
        assert np.all(fast.weights >= 0)
        assert np.all(fast.weights.sum(axis=2) <= 1 + 1e-12)
        rebuilt = np.einsum("tjc,jic->ti", fast.weights, cs.wrenches)
        np.testing.assert_allclose(rebuilt, fast.points, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), sphere=st.booleans())
def test_compiled_and_interpreted_are_bitwise_equal(data: st.DataObject, sphere: bool) -> None:
    """One source, the same operations: no BLAS, no basis — the same bits on every path."""
    cs, task = _random_system(data, sphere)
    with kernels.using(True):
        a = closest_points(cs.wrenches, task.requirements())
    with kernels.using(False):
        b = closest_points(cs.wrenches, task.requirements())
    np.testing.assert_array_equal(a.distances2, b.distances2)
    np.testing.assert_array_equal(a.weights, b.weights)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), sphere=st.booleans())
def test_error_is_zero_exactly_when_the_scale_reaches_one(
    data: st.DataObject, sphere: bool
) -> None:
    cs, task = _random_system(data, sphere)
    reqs = task.requirements()
    assume(reqs.shape[0] > 0 and _apart(cs))
    error = closest_points(cs.wrenches, reqs).error
    scale = task_scale(cs.wrenches, reqs)
    assert error >= 0
    assert math.isfinite(error)
    assert scale >= 0
    # Away from the boundary (k* = 1 exactly) the two agree; "zero" is relative to the task's
    # size (a load of 1e-65 has an error of 1e-130 where nothing can apply it).
    assume(abs(scale - 1) > 1e-6)
    assert (error <= 1e-18 * float((reqs**2).sum())) == (scale > 1)


@settings(max_examples=80, deadline=None)
@given(data=st.data(), sphere=st.booleans())
def test_gradient_matches_one_sided_differences_away_from_kinks(
    data: st.DataObject, sphere: bool
) -> None:
    cs, task = _random_system(data, sphere)
    reqs = task.requirements()
    assume(reqs.shape[0] > 0)
    k = len(cs)
    free = data.draw(st.lists(st.booleans(), min_size=k, max_size=k))
    from mansoc.domain.conditioning import error_gradient

    for spread in (False, True):
        with kernels.using(False):
            near = closest_points(cs.wrenches, reqs)
            base = near.spread if spread else near.error
            analytic = distance_gradient(near, *cs.wrench_derivatives, free, spread=spread)
        assert np.all(analytic[~np.array(free, dtype=bool)] == 0.0)  # a fixed contact: none
        with kernels.using(True):
            compiled = error_gradient(cs, task, free, spread=spread)
        np.testing.assert_allclose(compiled, analytic, atol=1e-9)
        h = 1e-7
        w = cs.wrenches
        for i in (i for i in range(k) if free[i]):
            for j, dw in enumerate(cs.wrench_derivatives):
                plus, minus = w.copy(), w.copy()
                plus[i] += h * dw[i]
                minus[i] -= h * dw[i]
                after, before = closest_points(plus, reqs), closest_points(minus, reqs)
                forward = ((after.spread if spread else after.error) - base) / h
                backward = (base - (before.spread if spread else before.error)) / h
                scale = max(1.0, abs(forward), abs(backward))
                # A kink (the closest point's weights not unique, or its face changing, or for
                # the spread a requirement crossing MET) has two one-sided slopes; the gradient
                # is defined away from them.
                if abs(forward - backward) > 1e-4 * scale:
                    continue
                assert analytic[i, j] == pytest.approx((forward + backward) / 2, abs=1e-4 * scale)


def test_gradient_known_single_contact() -> None:
    """One contact under a −y load and unit robustness: the least error is at +y (u = 90°),
    so the gradient in u is negative below it and positive above."""
    load = Task.uniform(1.0, (0, -1, 0, 0, 0, 0))
    for u_deg, sign in ((60, -1), (120, 1)):
        cs = _system([u_deg])
        near = closest_points(cs.wrenches, load.requirements())
        g = distance_gradient(near, *cs.wrench_derivatives, [True])
        assert np.sign(g[0, 0]) == sign


def test_task_scale_of_one_contact() -> None:
    """One contact at +y pushes along −y with at most unit force, and pulls nowhere: k* is 1
    along −y (with the requirement's size divided out) and 0 along +y; a contact of one
    column (friction 0, one edge) is no different."""
    w = _system([90]).wrenches
    assert task_scale(w, [[0, -1, 0, 0, 0, 0]]) == pytest.approx(1.0, abs=1e-9)
    assert task_scale(w, [[0, -2, 0, 0, 0, 0]]) == pytest.approx(0.5, abs=1e-9)
    assert task_scale(w, [[0, -0.5, 0, 0, 0, 0]]) == pytest.approx(2.0, abs=1e-9)
    assert task_scale(w, [[0, 1, 0, 0, 0, 0]]) == 0.0
    assert task_scale(w, np.array([[0, -2, 0, 0, 0, 0], [0, -0.5, 0, 0, 0, 0]])) == pytest.approx(
        0.5
    )
    assert task_scale(w, np.array([[0, -2, 0, 0, 0, 0], np.zeros(6)])) == pytest.approx(
        0.5
    )  # 0: none
    frictionless = GraspObject.with_friction(Cylinder(0.0508), 0.0)
    one = frictionless.contacts(np.radians([90.0]), np.zeros(1)).wrenches[:, :, :1]
    assert task_scale(one, [[0, -1, 0, 0, 0, 0]]) == pytest.approx(1.0, abs=1e-9)


def test_the_qp_definition_prints_nothing_and_takes_every_option(
    capfd: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    closest_points_qp(_system([0, 120, 240]).wrenches, UNIT.requirements())
    out, err = capfd.readouterr()
    assert out == ""
    assert err == ""
    # HiGHS keeps its default for an option out of range: that is an error here.
    bad = (*wrench_set._HIGHS_OPTIONS[:3], ("primal_feasibility_tolerance", 1e-12))
    monkeypatch.setattr(wrench_set, "_HIGHS_OPTIONS", bad)
    with pytest.raises(RuntimeError, match="primal_feasibility_tolerance"):
        closest_points_qp(_system([0, 120, 240]).wrenches, UNIT.requirements())


def test_highs_alone_is_within_its_tolerance_on_a_plain_grasp(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Without the polish, HiGHS's own point (at its tightest tolerances) is within 1e-12 of
    the closest point for three contacts well apart: the tolerances are in force."""
    monkeypatch.setattr(wrench_set, "_polish", lambda w, own, k, target, lam: lam)
    cs = _system([0, 120, 240], [0.01, -0.02, 0.0])
    reqs = Task.uniform(1.0, (0.3, -0.5, 0.2, 0.0, 0.1, 0.0)).requirements()
    raw = closest_points_qp(cs.wrenches, reqs)
    exact = closest_points(cs.wrenches, reqs)
    np.testing.assert_allclose(raw.distances2, exact.distances2, rtol=0, atol=1e-12)


def test_no_contacts_scale_no_requirement() -> None:
    assert task_scale(np.zeros((0, 6, 5)), UNIT.requirements()) == 0.0
    assert task_scale(np.zeros((0, 6, 5)), np.zeros((1, 6))) == float("inf")  # nothing asked


def test_the_spread_counts_how_far_each_requirement_is_beyond_met() -> None:
    """``Σ_T max(|T − Π_C(T)| − MET, 0)``: requirements within MET count 0, the others their
    distance beyond it; the error is the plain sum of squared distances."""
    d = np.array([0.0, 0.5 * MET, 0.3, 2.0])
    near = Closest(np.zeros((4, 6)), d**2, np.zeros((4, 6)), np.zeros((4, 1, 5)))
    assert near.spread == pytest.approx((0.3 - MET) + (2.0 - MET), rel=1e-12)
    assert near.error == pytest.approx(float(np.sum(d**2)), rel=1e-15)
    none = Closest(np.zeros((0, 6)), np.zeros(0), np.zeros((0, 6)), np.zeros((0, 1, 5)))
    assert none.spread == 0.0
    assert none.error == 0.0
    # And from a real system: a requirement met costs nothing, one unmet its distance.
    near = closest_points(_system([0, 120, 240]).wrenches, UNIT.requirements())
    expected = sum(max(math.sqrt(x) - MET, 0.0) for x in near.distances2)
    assert near.spread == pytest.approx(expected, rel=1e-12)


def test_closest_points_is_a_frozen_value_and_checks_its_wrenches() -> None:
    near = closest_points(_system([0, 120, 240]).wrenches, UNIT.requirements())
    with pytest.raises(dataclasses.FrozenInstanceError):
        near.points = np.zeros((12, 6))  # type: ignore[misc]
    assert {near: 1}[near] == 1  # hashed by identity: its arrays have no hash
    # Each wrong in one way only: two axes, four, five rows, seven.
    shapes = ((5, 6), (6, 5), (2, 6, 6, 5), (3, 5, 5), (3, 7, 5))
    for bad in (np.zeros(shape) for shape in shapes):
        for find in (closest_points, closest_points_qp):
            with pytest.raises(ValueError, match="contact wrenches must be"):
                find(bad, UNIT.requirements())


def test_the_qp_solves_a_frictionless_system_once_per_distinct_column(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Friction 0 repeats each contact's normal five times: the QP keeps one column per
    contact (the weight on the first) and finds the nearest points the active-set solver finds."""
    frictionless = GraspObject.with_friction(Cylinder(0.0508), 0.0)
    w = frictionless.contacts(np.radians([0, 100, 200, 300]), [0.0, 0.01, -0.01, 0.02]).wrenches
    reqs = Task.uniform(1.0, (0, -1, 0, 0, 0, 0)).requirements()
    sizes = _spy_on_highs(monkeypatch)
    qp = closest_points_qp(w, reqs)
    assert [columns for _, columns in sizes] == [4] * len(reqs)  # one per contact, not 4 × 5
    exact = closest_points(w, reqs)
    np.testing.assert_allclose(qp.distances2, exact.distances2, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(qp.points, exact.points, atol=1e-5)
    assert np.all(qp.weights[:, :, 1:] == 0.0)  # the repeats carry nothing
    np.testing.assert_allclose(qp.weights.sum(axis=2), exact.weights.sum(axis=2), atol=1e-5)


# Contacts 1 mrad apart: HiGHS's QP stops 5e-10 to 6e-8 above the optimum on these (found
# by a search of 150 random systems); the exact active-set steps after it (the polish) reach it.
NEARLY_COINCIDENT = [
    # sphere, μ, u (deg), v (m), robustness, load
    (False, 0.756, [-166.125, -166.068], [-0.0232, -0.0232],
     [1.45, 1.74, 0.1, 1.36, 0.88, 0.83], [0.83, -0.77, 0.05, -0.96, -0.43, 0.13]),
    (True, 1.161, [82.824, 82.881, -48.879], [0.0024, 0.0024, -0.0295],
     [0.56, 0.09, 0.48, 0.84, 1.72, 1.84], [-1.92, -0.16, 0.73, 1.01, -1.36, -1.97]),
    (False, 0.081, [7.722, 7.779], [-0.0295, -0.0295],
     [1.95, 1.61, 0.65, 1.89, 0.95, 0.51], [-0.62, -0.91, 0.78, -0.5, 0.31, 0.48]),
    (True, 0.574, [95.262, 95.319], [-0.0078, -0.0078],
     [1.71, 0.96, 0.15, 0.96, 0.09, 0.64], [1.59, -0.62, -0.67, -0.78, 0.28, -0.0]),
]  # fmt: skip


@pytest.mark.parametrize("case", NEARLY_COINCIDENT)
def test_the_definition_is_exact_on_nearly_coincident_contacts(case: tuple) -> None:  # type: ignore[type-arg]
    sphere, mu, u, v, robustness, load = case
    obj = GraspObject.with_friction(Sphere(0.05) if sphere else Cylinder(0.0508), mu)
    cs = obj.contacts(np.radians(u), np.array(v))
    reqs = Task(np.array(robustness), np.array(load)).requirements()
    definition = closest_points_qp(cs.wrenches, reqs)
    fast = closest_points(cs.wrenches, reqs)
    np.testing.assert_allclose(definition.distances2, fast.distances2, rtol=0, atol=1e-13)
    assert np.all(definition.weights >= 0)
    assert np.all(definition.weights.sum(axis=2) <= 1 + 1e-15)


def _spy_on_highs(
    monkeypatch: pytest.MonkeyPatch, refuse: str | None = None
) -> list[tuple[int, int]]:
    """Record the rows and columns of every QP HiGHS is given (k rows for the λ form, 6 + k
    for the x form), refusing the form named ("x" or "lambda") as if HiGHS had failed on it."""
    sizes: list[tuple[int, int]] = []
    solve = wrench_set._solve

    def spy(model):  # type: ignore[no-untyped-def]
        sizes.append((int(model.lp_.num_row_), int(model.lp_.num_col_)))
        form = "x" if float(model.lp_.col_lower_[0]) < 0 else "lambda"  # x is free, λ ≥ 0
        return None if form == refuse else solve(model)

    monkeypatch.setattr(wrench_set, "_solve", spy)
    return sizes


def test_the_qp_is_solved_in_lambda_and_the_x_form_is_its_fallback(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A plain system solves in the λ form, never reaching the x form; with the λ form refused,
    the x form alone finds the same closest points."""
    cs = _system([0, 120, 240])
    reqs = UNIT.requirements()
    exact = closest_points(cs.wrenches, reqs)
    sizes = _spy_on_highs(monkeypatch, refuse="x")
    direct = closest_points_qp(cs.wrenches, reqs)
    assert [rows for rows, _ in sizes] == [3] * len(reqs)  # one λ-form QP each, no fallback
    np.testing.assert_allclose(direct.distances2, exact.distances2, atol=1e-12)
    monkeypatch.undo()
    sizes = _spy_on_highs(monkeypatch, refuse="lambda")
    fallback = closest_points_qp(cs.wrenches, reqs)
    assert [rows for rows, _ in sizes] == [3, 9] * len(reqs)
    np.testing.assert_allclose(fallback.distances2, exact.distances2, atol=1e-12)
    np.testing.assert_allclose(fallback.points, exact.points, atol=1e-6)
    monkeypatch.setattr(wrench_set, "_solve", lambda model: None)
    with pytest.raises(RuntimeError, match="did not solve in either form"):
        closest_points_qp(cs.wrenches, reqs)
    monkeypatch.undo()
    # One contact (k = 1, five columns): the x form's rows and Hessian sized for it.
    single = _system([90])
    load = Task.uniform(1.0, (0, -1, 0, 0, 0, 0)).requirements()
    _spy_on_highs(monkeypatch, refuse="lambda")
    alone = closest_points_qp(single.wrenches, load)
    np.testing.assert_allclose(
        alone.distances2, closest_points(single.wrenches, load).distances2, atol=1e-12
    )
    # And one column (a frictionless contact's repeats dropped): 7 variables, 7 rows.
    frictionless = GraspObject.with_friction(Cylinder(0.0508), 0.0)
    w = frictionless.contacts(np.radians([90.0]), np.zeros(1)).wrenches
    column = closest_points_qp(w, load)
    np.testing.assert_allclose(column.distances2, closest_points(w, load).distances2, atol=1e-12)


def test_an_over_budget_contact_is_scaled_back_to_its_budget() -> None:
    lam = np.array([0.75, 0.75, 0.2, 0.3, 0.0])
    out = _feasible(lam, [0, 0, 1, 1, 2], 3)
    np.testing.assert_allclose(out, [0.5, 0.5, 0.2, 0.3, 0.0], rtol=0, atol=1e-16)


# The polish's steps on hand-solved problems: columns e0, e1 of one contact (owner 0 for both),
# so that λ is the point itself and C's budget is λ0 + λ1 ≤ 1.
_E = np.eye(6)[:, :2]
_ONE = np.array([0, 0])


def _target(x: float, y: float) -> np.ndarray:
    return np.array([x, y, 0.0, 0.0, 0.0, 0.0])


def test_a_kkt_step_stops_where_a_weight_reaches_zero() -> None:
    # Least squares wants (2, −1); from (¼, ¼) the step meets λ1 = 0 a fifth of the way.
    lam = np.array([0.25, 0.25])
    out = _kkt_step(_E, _ONE, 1, _target(2, -1), lam, np.array([0, 1]))
    np.testing.assert_allclose(out, [0.6, 0.0], rtol=0, atol=1e-15)
    assert out[1] == 0.0


def test_a_kkt_step_stops_at_the_contact_budget() -> None:
    # Least squares wants (2, 2); from (¼, ¼) the budget Σ λ ≤ 1 stops it at (½, ½).
    out = _kkt_step(_E, _ONE, 1, _target(2, 2), np.array([0.25, 0.25]), np.array([0, 1]))
    np.testing.assert_allclose(out, [0.5, 0.5], rtol=0, atol=1e-15)
    # Two contacts, one column each: the first budget to bind stops the whole step, a third
    # of the way to (2, 0.5).
    two = _kkt_step(
        _E, np.array([0, 1]), 2, _target(2, 0.5), np.array([0.5, 0.25]), np.array([0, 1])
    )
    np.testing.assert_allclose(two, [1.0, 1 / 3], rtol=0, atol=1e-15)


def test_a_kkt_step_holds_an_exhausted_budget() -> None:
    # At Σ λ = 1 the step moves along the budget's edge: to the projection of (0.2, 0.9)
    # onto λ0 + λ1 = 1, (0.15, 0.85), which is the closest point.
    lam = np.array([0.5, 0.5])
    out = _kkt_step(_E, _ONE, 1, _target(0.2, 0.9), lam, np.array([0, 1]))
    np.testing.assert_allclose(out, [0.15, 0.85], rtol=0, atol=1e-15)
    assert out.sum() == pytest.approx(1.0, abs=1e-15)
    # From the optimum the step goes nowhere.
    best = np.array([0.15, 0.85])
    again = _kkt_step(_E, _ONE, 1, _target(0.2, 0.9), best, np.array([0, 1]))
    np.testing.assert_allclose(again, best, rtol=0, atol=1e-15)
    # And an empty support has no step.
    assert _kkt_step(_E, _ONE, 1, _target(0.2, 0.9), lam, np.array([], dtype=int)) is lam


def test_the_most_improving_column_prices_an_exhausted_budget() -> None:
    # From 0 towards (2, −1): only e0 lowers the distance.
    assert _most_improving(_E, _ONE, 1, _target(2, -1), np.zeros(2)) == 0
    # At (1, 0), on the budget: e1 pays e0's multiplier (2, the gradient's −2 on e0): for a
    # target (2, 1.5) its reduced cost is −3 + 2 < 0, for (2, 0.5) it is −1 + 2 > 0.
    at_budget = np.array([1.0, 0.0])
    assert _most_improving(_E, _ONE, 1, _target(2, 1.5), at_budget) == 1
    assert _most_improving(_E, _ONE, 1, _target(2, 0.5), at_budget) is None
    # Off the budget nothing is paid: e1 improves (2, 0.5) from (0.5, 0).
    assert _most_improving(_E, _ONE, 1, _target(2, 0.5), np.array([0.5, 0.0])) == 1
    # At the closest point, none.
    assert _most_improving(_E, _ONE, 1, _target(0.2, 0.9), np.array([0.15, 0.85])) is None


def test_the_polish_reaches_the_closest_point_from_a_near_one() -> None:
    # From (0.4, 0), e1 unused: the step on e0 alone goes to (0.2, 0); e1 joins and the step
    # stops at the budget, (0.2, 0.8); a last step along the budget's edge lands on the
    # closest point, the projection (0.15, 0.85).
    out = _polish(_E, [0, 0], 1, _target(0.2, 0.9), np.array([0.4, 0.0]))
    np.testing.assert_allclose(out, [0.15, 0.85], rtol=0, atol=1e-15)
    out = _polish(_E, [0, 0], 1, _target(0.3, 0.2), np.array([0.1, 0.0]))
    np.testing.assert_allclose(out, [0.3, 0.2], rtol=0, atol=1e-15)


def test_a_kkt_step_clears_the_round_off_of_a_weight_it_zeroes() -> None:
    # lam + reach · step leaves λ1 at 5.6e-17 here: a weight the step takes to 0 is 0.
    out = _kkt_step(_E, _ONE, 1, _target(0.6, -0.3), np.array([0.2, 0.45]), np.array([0, 1]))
    np.testing.assert_allclose(out, [0.44, 0.0], rtol=0, atol=1e-15)
    assert out[1] == 0.0
    # A weight stepping down by less than 1 meets 0 too: a third of the way to (2, −0.5).
    out = _kkt_step(_E, _ONE, 1, _target(2, -0.5), np.array([0.25, 0.25]), np.array([0, 1]))
    np.testing.assert_allclose(out, [0.25 + 1.75 / 3, 0.0], rtol=0, atol=1e-15)


def test_a_kkt_step_on_one_column_and_on_none() -> None:
    out = _kkt_step(_E, _ONE, 1, _target(0.5, 3), np.array([0.25, 0.0]), np.array([0]))
    np.testing.assert_allclose(out, [0.5, 0.0], rtol=0, atol=1e-15)
    # No support, no step — even where 0 would be nearer the target.
    lam = np.array([0.5, 0.5])
    assert _kkt_step(_E, _ONE, 1, _target(-1, -1), lam, np.array([], dtype=int)) is lam


def test_a_held_budget_counts_only_its_own_contact() -> None:
    # Contact 0 (e0, e1) at its budget, contact 1 (e2) free: along contact 0's edge to
    # (0.15, 0.85) and contact 1 to 0.6, the closest point of (0.2, 0.9, 0.6).
    w = np.eye(6)[:, :3]
    target = np.array([0.2, 0.9, 0.6, 0.0, 0.0, 0.0])
    out = _kkt_step(w, np.array([0, 0, 1]), 2, target, np.array([0.5, 0.5, 0.25]), np.arange(3))
    np.testing.assert_allclose(out, [0.15, 0.85, 0.6], rtol=0, atol=1e-15)


def test_a_kkt_step_never_leaves_a_budget_exceeded() -> None:
    # HiGHS left the contact 1e-10 over its budget; the step, cut short where λ1 meets 0,
    # would keep 2e-11 of it: no step (the caller scales the weights back).
    lam = np.array([0.5 + 1e-10, 0.5])
    assert _kkt_step(_E, _ONE, 1, _target(1.2, -0.1), lam, np.array([0, 1])) is lam


def test_the_most_improving_column_ignores_round_off_sized_reduced_costs() -> None:
    # e1's reduced cost is −2y: an improvement below 1e-13 (relative to the gradient, at
    # least 1) is none.
    lam = np.array([0.5, 0.0])
    assert _most_improving(_E, _ONE, 1, _target(0.5, 8e-14), lam) == 1
    assert _most_improving(_E, _ONE, 1, _target(0.5, 4e-14), lam) is None
    assert _most_improving(_E, _ONE, 1, _target(0.5, 1e-15), lam) is None
    # With a gradient of 20 (on e0) the bar is 2e-12.
    assert _most_improving(_E, _ONE, 1, _target(10.5, 5e-13), lam) is None
    assert _most_improving(_E, _ONE, 1, _target(10.5, 2e-12), lam) == 1


def test_the_most_improving_column_pays_only_a_binding_budget_and_its_own() -> None:
    # At (1, 0), on the budget, a used column with a positive gradient prices nothing, and
    # a price below 1 is paid as it is.
    at_budget = np.array([1.0, 0.0])
    assert _most_improving(_E, _ONE, 1, _target(0.5, 0.0), at_budget) is None
    assert _most_improving(_E, _ONE, 1, _target(1.2, 0.5), at_budget) == 1
    # Two contacts (e0, e1) and (e2, e3): each budget is priced from its own used columns.
    w = np.eye(6)[:, :4]
    own = np.array([0, 0, 1, 1])
    first = np.array([2.0, 2.5, 3.0, 0.0, 0.0, 0.0])  # contact 0 bound: e1 pays 2, not 5
    assert _most_improving(w, own, 2, first, np.array([1.0, 0.0, 0.5, 0.0])) == 1
    second = np.array([3.0, 0.0, 2.0, 2.5, 0.0, 0.0])  # contact 1 bound: e3 pays 2, not 5
    assert _most_improving(w, own, 2, second, np.array([0.5, 0.0, 1.0, 0.0])) == 3


def test_the_spread_gradient_by_hand() -> None:
    """One contact of one column, weight 1, one requirement with residual r: the error's
    gradient is −2 r · ∂w λ, the spread's −r̂ · ∂w (the error's over 2|r|), and 0 for a
    requirement already met (|r| within MET), however small its residual is not."""
    du = np.zeros((1, 6, 1))
    du[0, 0, 0] = 1.0
    dv = np.zeros((1, 6, 1))
    dv[0, 1, 0] = 1.0
    weights = np.ones((1, 1, 1))
    for size, spread_u in ((2 * MET, -0.6), (0.5 * MET, 0.0)):
        r = size * np.array([0.6, 0.8, 0.0, 0.0, 0.0, 0.0])
        near = Closest(r[None], np.array([r @ r]), np.zeros((1, 6)), weights)
        error = distance_gradient(near, du, dv, [True])
        np.testing.assert_allclose(error, [[-2 * r[0], -2 * r[1]]], rtol=1e-12, atol=0)
        np.testing.assert_array_equal(distance_gradient(near, du, dv, [True], spread=False), error)
        spread = distance_gradient(near, du, dv, [True], spread=True)
        np.testing.assert_allclose(spread, [[spread_u, spread_u * 4 / 3]], rtol=1e-12, atol=0)
    # Met is within MET, its end included; a requirement met exactly divides by nothing.
    r = MET * np.array([0.6, 0.8, 0.0, 0.0, 0.0, 0.0])
    for d2 in (MET * MET, 0.0):
        near = Closest(r[None], np.array([d2]), np.zeros((1, 6)), weights)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            spread = distance_gradient(near, du, dv, [True], spread=True)
        np.testing.assert_array_equal(spread, [[0.0, 0.0]])


def _jacobian_case(
    data: st.DataObject, sphere: bool
) -> tuple[ContactSystem, np.ndarray, np.ndarray, Closest, np.ndarray]:
    """A random grasp with requirements, free contacts drawn, its closest points (numpy path)
    and their face-held Jacobian."""
    cs, task = _random_system(data, sphere)
    reqs = task.requirements()
    assume(reqs.shape[0] > 0)
    k = len(cs)
    free = np.array(data.draw(st.lists(st.booleans(), min_size=k, max_size=k)))
    with kernels.using(False):
        near = closest_points(cs.wrenches, reqs)
    return (
        cs,
        reqs,
        free,
        near,
        wrench_set.distance_jacobian(near, cs.wrenches, *cs.wrench_derivatives, free),
    )


@settings(max_examples=60, deadline=None)
@given(data=st.data(), sphere=st.booleans())
def test_the_face_held_jacobian_gives_the_gradient_and_the_residuals_normal_change(
    data: st.DataObject, sphere: bool
) -> None:
    """``distance_jacobian``: each face direction is orthogonal to its residual (the closest
    point's optimality), ``2 Σ_T J_Tᵀ r_T`` is the envelope gradient, fixed contacts and met
    requirements have none, and the residuals' central differences, projected onto the face's
    normal space, are ``J`` where the weights are unique, away from kinks."""
    cs, reqs, free, near, jac = _jacobian_case(data, sphere)
    # Contacts nearer than a fingertip make W's columns parallel to ~1e-5: their faces are
    # round-off (as for the QP definition, _apart).
    assume(_apart(cs))
    k = len(cs)
    w = cs.wrenches
    du, dv = cs.wrench_derivatives
    assert jac.shape == (reqs.shape[0], 6, k, 2)
    assert np.all(jac[:, :, ~free] == 0.0)
    assert np.all(jac[near.distances2 <= 0.0] == 0.0)
    dirs = wrench_set.face_directions(near, w)
    scale = max(1.0, float(np.abs(w).max()))
    # Optimality: a residual is orthogonal to every direction along its face, to within the
    # ties' tolerance (met ones are round-off, their directions noise).
    met = near.distances2 <= MET**2
    longest = float(np.max(np.linalg.norm(w, axis=1)))  # the ties' scale: the longest column
    tied = wrench_set.FACE_TOLERANCE * np.linalg.norm(near.residuals, axis=1) * longest
    along = np.abs(np.einsum("ti,tin->tn", near.residuals, dirs))
    assert np.all(along[~met] <= (tied[:, None] + 1e-12 * scale**2)[~met])
    # 2 Σ Jᵀr is the envelope gradient to within what the ties' tolerance leaves of r along
    # the face (1e-9 of |r| per direction, times the derivative wrenches).
    gradient = 2.0 * np.einsum("tiab,ti->ab", jac, near.residuals)
    motion = max(1.0, float(np.abs(du).max()), float(np.abs(dv).max()))
    reach = float(np.abs(near.residuals).max(initial=0.0))
    np.testing.assert_allclose(
        gradient,
        distance_gradient(near, du, dv, free),
        atol=1e-9 * scale**2 + 1e-7 * motion * reach * scale,
    )
    h = 1e-7
    columns = np.moveaxis(w, 1, 0).reshape(6, -1)
    for t in np.flatnonzero(near.distances2 > MET**2):
        # Where the closest point's weights are not unique (dependent weighted columns:
        # coincident contacts, say) the weights shift between them as a contact moves; J holds
        # one representation, the true change is the least over them. Compare where unique.
        used = columns[:, near.weights[t].reshape(-1) > 0]
        if used.shape[1] and np.linalg.matrix_rank(used, tol=1e-6) < used.shape[1]:
            continue
        basis, sv, _ = np.linalg.svd(dirs[t], full_matrices=False)
        basis = basis[:, sv > wrench_set.FACE_TOLERANCE * scale]
        normal = np.eye(6) - basis @ basis.T
        for i in np.flatnonzero(free):
            for q, dw in enumerate((du, dv)):
                plus, minus = w.copy(), w.copy()
                plus[i] += h * dw[i]
                minus[i] -= h * dw[i]
                ahead = closest_points(plus, reqs[t : t + 1]).residuals[0]
                behind = closest_points(minus, reqs[t : t + 1]).residuals[0]
                here = near.residuals[t]
                forward, backward = (ahead - here) / h, (here - behind) / h
                size = max(1.0, float(np.abs(forward).max()), float(np.abs(backward).max()))
                if np.abs(forward - backward).max() > 1e-4 * size:
                    continue  # a kink: the face changes within h
                np.testing.assert_allclose(
                    normal @ (forward + backward) / 2, jac[t, :, i, q], atol=1e-4 * size
                )


@settings(max_examples=40, deadline=None)
@given(data=st.data(), sphere=st.booleans())
def test_the_compiled_jacobian_is_the_definition(data: st.DataObject, sphere: bool) -> None:
    from mansoc.domain import _bindings

    cs, reqs, free, near, jac = _jacobian_case(data, sphere)
    w = cs.wrenches
    du, dv = cs.wrench_derivatives
    cjac, res, d2, grad = _bindings.distance_jacobian(
        w, du, dv, np.flatnonzero(free).astype(np.intp), reqs, wrench_set.FACE_TOLERANCE
    )
    np.testing.assert_array_equal(d2, near.distances2)
    np.testing.assert_array_equal(res, near.residuals)
    scale = max(1.0, float(np.abs(w).max()), float(np.abs(du).max()), float(np.abs(dv).max()))
    # A met requirement's (within MET of C) residual direction, hence its face, is round-off:
    # its rows are no part of the Gauss-Newton solve, and the two bases may read it apart.
    live = near.distances2 > MET**2
    np.testing.assert_allclose(cjac[live], jac[live], rtol=0, atol=1e-9 * scale)
    envelope = distance_gradient(near, du, dv, free)
    np.testing.assert_allclose(grad, envelope, rtol=0, atol=1e-9 * scale**2)


def test_a_contact_at_its_unit_force_slides_over_its_pyramids_base() -> None:
    """One contact under a large push along its normal: the closest point is the unit normal
    force, on the face of ``C`` that is the pyramid's base — two directions (the tangential
    forces with their torques) whatever columns the weights happen to use, never the normal
    (more force would leave ``C``). Moving the contact round the cylinder then changes the
    residual only in the normal space of that face: the friction force follows."""
    cs = _system([0.0])
    n = np.asarray(cs.frame.n)[0]
    req = np.concatenate([3.0 * n, np.zeros(3)])[None]
    near = closest_points(cs.wrenches, req)
    assert near.weights.sum() == pytest.approx(1.0)
    dirs = wrench_set.face_directions(near, cs.wrenches)[0]
    sv = np.linalg.svd(dirs, compute_uv=False)
    assert int(np.sum(sv > 1e-9 * sv[0])) == 2
    np.testing.assert_allclose(near.residuals[0] @ dirs, 0.0, atol=1e-12)
    jac = wrench_set.distance_jacobian(near, cs.wrenches, *cs.wrench_derivatives, [True])
    np.testing.assert_allclose(jac[0, :, 0, 0] @ dirs, 0.0, atol=1e-12)
