from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mansoc.domain.contact import Frictionless
from mansoc.domain.grasp import GraspObject
from mansoc.domain.objects import Cylinder
from mansoc.domain.task import Task, capability, evaluate_task
from tests.strategies import Surface, grasps

R = 0.0508  # the paper's 4 in diameter cylinder
CYL = GraspObject.with_friction(Cylinder(R), 0.5)
UNIT = Task.uniform(1.0)
LOAD_MINUS_Y = Task.uniform(1.0, [0, -1, 0, 0, 0, 0])


def test_requirement_set() -> None:
    task = Task(np.array([1, 0, 2, 0, 0, 0.5]), np.array([0, -1, 0, 0, 0, 0]))
    reqs = task.requirements()
    assert reqs.shape == (7, 6)
    np.testing.assert_allclose(reqs[2], [0, 0, 2, 0, 0, 0])
    np.testing.assert_allclose(reqs[3], [0, 0, -2, 0, 0, 0])
    np.testing.assert_allclose(reqs[-1], [0, -1, 0, 0, 0, 0])
    assert task.requirement_labels() == ["+fx", "-fx", "+fz", "-fz", "+tz", "-tz", "load"]
    assert Task(np.zeros(6), np.zeros(6)).requirements().shape == (0, 6)


def test_antipodal_pair_rank_5_error_2() -> None:
    ev = CYL.contacts([0.0, np.pi], [0.0, 0.0]).evaluate(UNIT)
    assert ev.rank == 5
    assert ev.error == pytest.approx(2.0, abs=1e-12)
    # Exactly the ±tx requirements are unmet, each by a unit.
    norms = dict(zip(UNIT.requirement_labels(), ev.residual_norms2, strict=True))
    assert norms["+tx"] == pytest.approx(1.0)
    assert norms["-tx"] == pytest.approx(1.0)
    assert sum(norms.values()) == pytest.approx(2.0)


def test_three_contacts_at_120_degrees() -> None:
    """Distance error 0.1359: about ±x the contacts can apply only 0.866 of a unit torque. The
    paper's formula depends on the basis within the repeated singular values' span: anything in
    [0, 0.0359]."""
    cs = CYL.contacts(np.radians([0, 120, 240]), np.zeros(3))
    ev = cs.evaluate(UNIT)
    assert ev.rank == 6
    assert ev.error == pytest.approx(0.1358983849, abs=1e-9)
    paper = cs.evaluate(Task.uniform(1.0, error="paper")).error
    assert -1e-12 <= paper <= 0.0358983849 + 1e-9


def test_one_sided_capability_of_a_single_contact() -> None:
    cs = CYL.contacts([np.pi / 2], [0.0])  # at +y, pushing in −y
    assert capability(np.array([0, -1.0, 0, 0, 0, 0]), cs.wrenches) == pytest.approx(1.0)
    assert capability(np.array([0, 1.0, 0, 0, 0, 0]), cs.wrenches) == pytest.approx(0.0)
    # Tangential capability is the friction coefficient.
    assert capability(np.array([1.0, 0, 0, 0, 0, 0]), cs.wrenches) == pytest.approx(0.5)


def test_load_within_and_beyond_capability() -> None:
    cs = CYL.contacts([np.pi / 2], [0.0])
    no_robustness = np.zeros(6)
    assert cs.evaluate(Task(no_robustness, np.array([0, -1.0, 0, 0, 0, 0]))).error == pytest.approx(
        0.0, abs=1e-12
    )
    # Unit normal force: a load of 2 leaves a deficiency of 1; a pull cannot be applied at all.
    assert cs.evaluate(Task(no_robustness, np.array([0, -2.0, 0, 0, 0, 0]))).error == pytest.approx(
        1.0
    )
    assert cs.evaluate(Task(no_robustness, np.array([0, 1.0, 0, 0, 0, 0]))).error == pytest.approx(
        1.0
    )


def test_figure_4_minimum_is_the_plus_y_point() -> None:
    """The distance error's least, 29/3, is at +y, on a plateau symmetric about it (about
    ±26°: the load's deficit traded against the robustness terms); only +y meets the load.
    The paper's formula has its least, 7, at +y alone."""
    u = np.radians(np.arange(-180, 180, 5))
    evs = [CYL.contacts([x], [0.0]).evaluate(LOAD_MINUS_Y) for x in u]
    errors = np.array([ev.error for ev in evs])
    assert errors.min() == pytest.approx(29 / 3, abs=1e-9)
    at = np.degrees(u[np.abs(errors - 29 / 3) < 1e-9])
    assert 90 in at
    np.testing.assert_allclose(np.sort(180 - at), np.sort(at))  # symmetric about +y
    load = [ev.residual_norms2[-1] for ev in evs]
    assert np.degrees(u[int(np.argmin(load))]) == pytest.approx(90.0)
    paper = [
        CYL.contacts([x], [0.0]).evaluate(Task.uniform(1.0, [0, -1, 0, 0, 0, 0], "paper")).error
        for x in u
    ]
    assert np.degrees(u[int(np.argmin(paper))]) == pytest.approx(90.0)
    assert min(paper) == pytest.approx(7.0)


def test_frictionless_antipodal_pair() -> None:
    obj = GraspObject(Cylinder(R), Frictionless(), R)
    ev = obj.contacts([0.0, np.pi], [0.0, 0.0]).evaluate(UNIT)
    assert ev.rank == 1
    assert ev.error == pytest.approx(10.0)  # only ±fx met of the twelve


@given(grasps(min_size=1, max_size=8), st.sampled_from(["distance", "paper"]))
def test_error_is_non_negative_finite_and_bounded(
    grasp: tuple[Surface, np.ndarray, np.ndarray, float], error: str
) -> None:
    """Any sphere or cylinder, 1-8 contacts anywhere on it, any friction, either error."""
    surface, u, v, mu = grasp
    task = Task(LOAD_MINUS_Y.robustness, LOAD_MINUS_Y.load, error=error)
    ev = GraspObject.with_friction(surface, mu).contacts(u, v).evaluate(task)
    assert np.isfinite(ev.error)
    assert ev.error >= 0.0
    # Each requirement's residual is never larger than the requirement itself.
    total = float(np.sum(task.requirements() ** 2))
    assert ev.error <= total + 1e-9


@pytest.mark.parametrize("error", ["distance", "paper"])
def test_empty_requirements_give_zero_error(error: str) -> None:
    from mansoc.domain.task import task_errors

    task = Task(np.zeros(6), np.zeros(6), error=error)
    w = CYL.contacts([0.0, 2.0], [0.0, 0.01]).wrenches
    ev = evaluate_task(w, task)
    assert ev.error == 0.0
    assert ev.rank == 5
    assert ev.residuals.shape == (0, 6)
    np.testing.assert_array_equal(task_errors(np.stack([w, 2 * w]), task), [0.0, 0.0])


@pytest.mark.parametrize("error", ["distance", "paper"])
def test_no_contacts_leave_every_requirement_unmet(error: str) -> None:
    """Either error with no contact at all: Σ_T |T|² (each requirement its own residual), one
    system at a time or a batch of them."""
    from mansoc.domain.task import task_errors

    for robustness, load in (
        (np.zeros(6), LOAD_MINUS_Y.load),
        (np.array([1.0, 1, 1, 0.5, 0.5, 0.5]), np.zeros(6)),
        (np.array([0.0, 2, 0, 0, 0, 0]), np.array([0, 0, 3.0, 0, 0, 0])),
    ):
        task = Task(robustness, load, error=error)  # type: ignore[arg-type]
        total = float(np.sum(task.requirements() ** 2))
        ev = evaluate_task(np.zeros((0, 6, 5)), task)
        assert ev.error == pytest.approx(total)
        assert ev.rank == 0
        assert ev.basis.shape == (6, 0)
        np.testing.assert_array_equal(ev.residuals, task.requirements())
        if error == "distance":
            assert ev.closest is not None
            np.testing.assert_array_equal(ev.closest, np.zeros_like(task.requirements()))
        else:
            assert ev.closest is None
        np.testing.assert_array_equal(task_errors(np.zeros((3, 0, 6, 5)), task), [total] * 3)


def test_task_validation() -> None:
    with pytest.raises(ValueError, match="non-negative"):
        Task(np.array([-1.0, 0, 0, 0, 0, 0]), np.zeros(6))
    with pytest.raises(ValueError, match="expected 6 numbers"):
        Task(np.ones(5), np.zeros(6))
    for robustness, load in ((np.nan, 0.0), (1.0, np.inf), (np.inf, np.nan)):
        with pytest.raises(ValueError, match="finite"):
            Task(np.full(6, robustness), np.full(6, load))
    with pytest.raises(ValueError, match="task error must be one of distance, paper"):
        Task(np.ones(6), np.zeros(6), error="nearest")  # type: ignore[arg-type]


def test_a_task_is_a_frozen_value_held_by_identity() -> None:
    task = Task.uniform()
    np.testing.assert_array_equal(task.robustness, np.ones(6))
    np.testing.assert_array_equal(task.load, np.zeros(6))
    assert task.error == "distance"
    assert task.distance
    assert not Task.uniform(error="paper").distance
    assert Task.uniform(0.5, (0, -1, 0, 0, 0, 0)).requirements().shape == (13, 6)
    with pytest.raises(dataclasses.FrozenInstanceError):
        task.error = "paper"  # type: ignore[misc]
    # Hashed and compared by identity (its arrays have no hash of their own): usable as a key.
    assert {task: 1}[task] == 1
    assert task != Task.uniform()
    assert "_requirements" not in repr(task)  # derived, not part of what a task is
    with pytest.raises(ValueError, match="read-only"):
        task.requirements()[0, 0] = 2.0
    evaluation = evaluate_task(np.zeros((0, 6, 5)), task)
    with pytest.raises(dataclasses.FrozenInstanceError):
        evaluation.error = 0.0  # type: ignore[misc]
    assert {evaluation: 1}[evaluation] == 1


def test_requirement_labels_name_each_row() -> None:
    task = Task(np.array([1.0, 0, 0, 0, 0, 0.5]), np.array([0, 0, 2.0, 0, 0, 0]))
    assert task.requirement_labels() == ["+fx", "-fx", "+tz", "-tz", "load"]
    assert len(task.requirement_labels()) == task.requirements().shape[0]
    pulled = Task(np.zeros(6), np.array([0, -1.0, 0, 0, 0, 0]))
    assert pulled.requirement_labels() == ["load"]
    assert Task(np.zeros(6), np.zeros(6)).requirement_labels() == []


@settings(max_examples=80, deadline=None)
@given(
    grasp=grasps(min_size=1, max_size=8),
    scale=st.floats(0.1, 2.0),
    robustness=st.lists(st.floats(0, 1), min_size=6, max_size=6),
    load=st.lists(st.floats(-1, 1), min_size=6, max_size=6),
    error=st.sampled_from(["distance", "paper"]),
)
def test_batched_task_errors_equal_one_at_a_time(
    grasp: tuple[Surface, np.ndarray, np.ndarray, float],
    scale: float,
    robustness: list[float],
    load: list[float],
    error: str,
) -> None:
    """The Hand Prerogative's batch (each system with its own basis and rank — a full one,
    a scaled one, one of rank 1, an empty one) gives exactly what evaluate_task gives for each
    system, for either error; any sphere or cylinder, 1-8 contacts anywhere on it."""
    from mansoc.domain.task import task_errors

    surface, u, v, mu = grasp
    base = GraspObject.with_friction(surface, mu).contacts(u, v).wrenches
    batch = np.stack([base, base * scale, base[:, :, :1] * np.ones_like(base), np.zeros_like(base)])
    task = Task(np.array(robustness), np.array(load), error=error)
    one = [evaluate_task(w, task).error for w in batch]
    np.testing.assert_allclose(task_errors(batch, task), one, rtol=1e-12, atol=1e-12)


@given(
    st.integers(1, 7).flatmap(
        lambda m: st.lists(
            st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=m, max_size=m),
            min_size=1,
            max_size=4,
        )
    )
)
def test_column_max_is_the_maximum_over_the_last_axis(rows: list[list[float]]) -> None:
    from mansoc.domain.task import column_max

    x = np.array(rows)
    np.testing.assert_array_equal(column_max(x), x.max(axis=-1))
    np.testing.assert_array_equal(column_max(x[None]), x.max(axis=-1)[None])


def test_the_capability_of_no_wrench_is_zero() -> None:
    for d_shape in ((6,), (4, 6), (2, 3, 6)):
        d = np.ones(d_shape) / np.sqrt(6)
        for w_shape in ((0, 6, 5), (3, 6, 0)):
            cap = capability(d, np.zeros(w_shape))
            assert cap.shape == d_shape[:-1]
            np.testing.assert_array_equal(cap, 0.0)


@pytest.mark.parametrize("scale", [2.0**-20, 0.5, 2.0**20])
def test_the_batch_draws_the_rank_where_evaluate_task_does(scale: float) -> None:
    """Systems with a singular value exactly at the rank tolerance (1e-9 of the largest: not
    counted), just above it, and well below it, at scales far from 1: the batch's basis (its
    own SVD) keeps exactly what evaluate_task's keeps, or the paper error tells."""
    from mansoc.domain.task import task_errors

    task = Task.uniform(error="paper")
    batch = np.stack(
        [np.diag([4, 2, 1, 1, 1, last])[None] * scale for last in (4e-9, 4.4e-9, 1e-10, 0.5)]
    )  # (4, 1, 6, 6): one contact of six columns each
    one = [evaluate_task(w, task) for w in batch]
    assert [e.rank for e in one] == [5, 6, 5, 6]
    np.testing.assert_allclose(task_errors(batch, task), [e.error for e in one], rtol=1e-13)
