"""The compiled kernels against the numpy code that defines what they compute."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mansoc.domain import _bindings, _compiled, kernel_args, kernels
from mansoc.domain.compliance import capacity_arrays, compliance_errors
from mansoc.domain.conditioning import displacement_arrays, hand_displacements
from mansoc.domain.contact import RANK_TOLERANCE, wrenches_of_forces
from mansoc.domain.finger import FingerModel
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import GraspObject
from mansoc.domain.hand import Hand, HandModel
from mansoc.domain.mesh import MeshSurface, frames_of_rows, walk_faces, walk_from
from mansoc.domain.objects import Cylinder, Sphere, Surface, SurfaceFrame
from mansoc.domain.task import Task, evaluate_task, task_errors
from mansoc.domain.workspace import WorkspaceModel

pytestmark = pytest.mark.skipif(not kernels.enabled(), reason="numba unavailable")


@pytest.fixture(scope="module")
def hand(utah_mit: HandModel, workspace: WorkspaceModel) -> Hand:
    return Hand(utah_mit, {name: workspace for name in utah_mit.finger_names})


def _rows(hand: Hand, n: int, seed: int) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """``n`` random (finger, hand frame, point) rows: points near the object, frames about the
    fig6 frame, so that some reach, some collide and some miss."""
    rng = np.random.default_rng(seed)
    base = Transform.from_xyz_rpy((-0.085, -0.135, 0.0), (90, 0, 90), degrees=True)
    names = list(rng.choice(hand.model.finger_names, n))
    frames = [base.displaced(np.concatenate([rng.normal(0, 0.01, 3), rng.normal(0, 0.1, 3)]))]
    frames += [f.displaced(rng.normal(0, 0.01, 6)) for f in frames * (n - 1)]
    angles = rng.uniform(-np.pi, np.pi, n)
    radius = rng.uniform(0.04, 0.09, n)
    points = np.stack([radius * np.cos(angles), radius * np.sin(angles), rng.normal(0, 0.03, n)], 1)
    rot = np.array([f.rotation for f in frames[:n]])
    shift = np.array([f.translation for f in frames[:n]])
    return names, rot, shift, points


@pytest.mark.parametrize(
    ("seed", "surface"),
    [
        (0, Cylinder(0.0508)),
        (1, Cylinder(0.0508)),
        (2, Cylinder(0.0508)),
        (3, Cylinder(0.0508, length=0.05)),  # the caps count in the clearance
        (4, Sphere(0.0508)),
    ],
    ids=["cylinder-0", "cylinder-1", "cylinder-2", "finite-cylinder", "sphere"],
)
def test_reach_rows_equal_the_numpy_definition(hand: Hand, seed: int, surface: Surface) -> None:
    """The kernel's reach, postures, indices, joint points and link clearance (collisions)
    against numpy's, for each surface the kernel's clearance knows."""
    names, rot, shift, points = _rows(hand, 400, seed)
    with kernels.using(True):
        fast = hand.reach_rows(names, rot, shift, points, surface)
    with kernels.using(False):
        ref = hand.reach_rows(names, rot, shift, points, surface)
    # Some of each kind, or the comparison says little.
    assert 0 < fast.reachable.sum() < len(names)
    assert fast.collides.any()
    np.testing.assert_array_equal(fast.reachable, ref.reachable)
    np.testing.assert_array_equal(fast.collides, ref.collides)
    np.testing.assert_allclose(fast.targets, ref.targets, rtol=0, atol=1e-15)
    # Newton stops once within 1e-7 m: a row may take one step more or less on either path,
    # so postures agree to the solver's tolerance, not to round-off.
    np.testing.assert_allclose(fast.joints, ref.joints, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.index, ref.index, rtol=1e-6, atol=0)
    seeded = np.isfinite(ref.residual)
    np.testing.assert_array_equal(np.isfinite(fast.residual), seeded)
    ok = ref.reachable
    assert np.all(fast.residual[ok] <= 1e-6)
    np.testing.assert_allclose(fast.points[ok], ref.points[ok], rtol=0, atol=1e-7)


def test_reach_rows_past_unseeded_and_non_finite_rows_equal_the_numpy_definition(
    hand: Hand,
) -> None:
    """Rows whose point is NaN or far from every finger's workspace (no seed bin) among
    ordinary ones: they reach nothing and keep no residual, and the rows after them are
    solved as numpy solves them."""
    names, rot, shift, points = _rows(hand, 60, 5)
    points[7] = np.nan
    points[20] = (1.0, 1.0, 1.0)  # a metre away: no bin near it
    points[33, 2] = np.inf
    with kernels.using(True):
        fast = hand.reach_rows(names, rot, shift, points, Cylinder(0.0508))
    with kernels.using(False):
        ref = hand.reach_rows(names, rot, shift, points, Cylinder(0.0508))
    assert not ref.reachable[[7, 20, 33]].any()
    np.testing.assert_array_equal(ref.residual[[7, 20, 33]], np.inf)
    np.testing.assert_array_equal(fast.residual[[7, 20, 33]], np.inf)
    assert ref.reachable[34:].any()
    np.testing.assert_array_equal(fast.reachable, ref.reachable)
    np.testing.assert_array_equal(np.isfinite(fast.residual), np.isfinite(ref.residual))
    np.testing.assert_allclose(fast.index, ref.index, rtol=1e-6, atol=0)


def test_reach_rows_at_a_singular_posture_have_no_nan(hand: Hand) -> None:
    """A point at the stretched finger's full reach: J loses rank; nothing is NaN and the
    posture does not count as reaching with an index of round-off."""
    spec = hand.model.finger("index")
    tip = spec.model.fk(np.zeros(4))  # straight out: singular
    point = Transform.identity().apply((spec.mount).apply(tip))
    out = hand.reach_rows(["index"], np.eye(3)[None], np.zeros((1, 3)), point[None])
    assert not np.isnan(out.index).any()
    assert out.index[0] == pytest.approx(0.0, abs=1e-9)
    assert not out.reachable[0]


def test_compliance_kernel_equals_the_numpy_definition(hand: Hand) -> None:
    obj = GraspObject.with_friction(Cylinder(0.0508), 0.5)
    cs = obj.contacts(np.radians([80, 95, 100, -90]), [0.03, 0.0, -0.03, 0.0])
    task = Task(robustness=np.ones(6), load=np.zeros(6))
    names = ["index", "middle", "ring", "thumb"]
    rng = np.random.default_rng(4)
    spec = hand.model.finger("index").model
    frames = 7
    joints = rng.uniform(spec.joint_min, spec.joint_max, (frames, 4, 4))
    joints[0, 1] = [0.0, 0.0, 0.0, 0.0]  # a singular finger: the eigen-decomposition path
    rot = np.array([Transform.from_xyz_rpy((0, 0, 0), rng.normal(0, 1, 3)).rotation] * frames)
    slots = hand.slot_arrays(names)
    fast = _bindings.compliance_errors(
        rot,
        joints,
        np.arange(4, dtype=np.intp),
        slots,
        cs.unit_forces,
        cs.wrenches,
        task.requirements(),
        RANK_TOLERANCE,
    )
    jjt, weight, reach = capacity_arrays(
        hand, np.repeat(rot, 4, axis=0), names * frames, joints.reshape(-1, 4)
    )
    ref = compliance_errors(
        cs,
        task,
        frames,
        np.repeat(np.arange(frames), 4),
        np.tile(np.arange(4), frames),
        jjt,
        weight / reach,
    )
    assert np.all(np.isfinite(fast))
    np.testing.assert_allclose(fast, ref, rtol=1e-10, atol=1e-14)


def _task_error(w: np.ndarray, task: Task) -> float:
    k, _, m = w.shape
    mat = np.ascontiguousarray(np.moveaxis(w, 0, 1).reshape(6, -1))
    return float(_compiled._task_error(mat, k, m, np.array(task.requirements()), RANK_TOLERANCE))


def test_task_error_of_known_systems() -> None:
    """The known examples under the paper's formula: antipodal contacts (rank 5, the SVD
    path) 2.0; three at 120° (full rank, repeated singular values) anything in [0, 0.0359]
    as the basis within their span turns."""
    obj = GraspObject.with_friction(Cylinder(0.0508), 0.5)
    task = Task(robustness=np.ones(6), load=np.zeros(6), error="paper")
    antipodal = obj.contacts([0.0, np.pi], [0.0, 0.0])
    assert _task_error(antipodal.wrenches, task) == pytest.approx(2.0, abs=1e-12)
    triple = obj.contacts(np.radians([0, 120, 240]), [0.0, 0.0, 0.0])
    assert -1e-12 <= _task_error(triple.wrenches, task) <= 0.0358983849 + 1e-9


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.sampled_from([0.0, 0.02]))
def test_the_hand_step_equals_the_numpy_definition(hand: Hand, seed: int, gain: float) -> None:
    """The whole hand's control step at a frame about fig6's: fingertips up to 2 mm from where
    the fingers are, postures across the ranges (one at its limits, one straight): the same
    joints, residuals, limits, weights, indices and joint points as the numpy definition."""
    from mansoc.domain.displacement import hand_step

    rng = np.random.default_rng(seed)
    names = ["index", "middle", "ring", "thumb"] * 2
    frame = Transform.from_xyz_rpy((-0.085, -0.135, 0.0), (90, 0, 90), degrees=True).displaced(
        np.concatenate([rng.normal(0, 0.01, 3), rng.normal(0, 0.1, 3)])
    )
    lo = np.array([hand.model.finger(n).model.joint_min for n in names])
    hi = np.array([hand.model.finger(n).model.joint_max for n in names])
    thetas = rng.uniform(lo, hi)
    thetas[0] = lo[0]  # at the limits
    thetas[1] = np.clip(np.zeros(4), lo[1], hi[1])  # straight: near a singularity
    tips = hand.finger_points_many(names, frame, thetas)[:, -1]
    tips = tips + rng.normal(0, 0.001, tips.shape)
    fast = hand_step(hand, names, frame, tips, thetas, gain)
    with kernels.using(False):
        ref = hand_step(hand, names, frame, tips, thetas, gain)
    assert np.isfinite(fast.joints).all()
    assert np.isfinite(fast.indices).all()
    np.testing.assert_allclose(fast.joints, ref.joints, rtol=0, atol=1e-7)
    np.testing.assert_allclose(fast.residuals, ref.residuals, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fast.within, ref.within)
    # The joints agree to 1e-7 rad (the Newton tolerance, reached by other round-off), and so
    # do what is taken of them, by their slopes.
    np.testing.assert_allclose(fast.weights, ref.weights, rtol=0, atol=1e-6)
    # W³ √det(J Jᵀ) against W³ Π σ_i: at the straight finger both are round-off (√ of a
    # determinant's ~1e-23 is ~1e-12), against indices of 1e-5..1e-3 elsewhere.
    np.testing.assert_allclose(fast.indices, ref.indices, rtol=1e-5, atol=1e-10)
    np.testing.assert_allclose(fast.points, ref.points, rtol=0, atol=1e-7)
    reached = ref.residuals < 1e-8
    assert reached.sum() >= 4  # most fingers reach their targets, or this says little
    np.testing.assert_array_equal(fast.residuals < 1e-8, reached)


@given(st.integers(0, 2**31))
def test_the_joint_torques_equal_the_numpy_definition(hand: Hand, seed: int) -> None:
    """``τ = Jᵀ f`` of the four fingers at postures across their ranges (one straight), forces
    of a few newtons in the object frame, at a frame about fig6's."""
    from mansoc.domain.hand import joint_torques

    rng = np.random.default_rng(seed)
    names = ["index", "middle", "ring", "thumb"]
    frame = Transform.from_xyz_rpy((-0.085, -0.135, 0.0), (90, 0, 90), degrees=True).displaced(
        rng.normal(0, 0.1, 6)
    )
    lo = np.array([hand.model.finger(n).model.joint_min for n in names])
    hi = np.array([hand.model.finger(n).model.joint_max for n in names])
    joints = rng.uniform(lo, hi)
    joints[1] = np.clip(np.zeros(4), lo[1], hi[1])
    forces = rng.normal(0, 3.0, (4, 3))
    fast = joint_torques(hand, names, frame, joints, forces)
    with kernels.using(False):
        ref = joint_torques(hand, names, frame, joints, forces)
    assert fast.shape == (4, 4)
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-14)
    # The power balance: τ·θ̇ = f·v for any joint rate (v = J θ̇, the base frame's).
    rates = rng.normal(0, 1, 4)
    rots, _ = hand.finger_bases(names, frame)
    for n, name in enumerate(names):
        v = rots[n] @ (hand.model.finger(name).model.jacobian(joints[n]) @ rates)
        assert fast[n] @ rates == pytest.approx(forces[n] @ v, rel=1e-9, abs=1e-12)


@given(
    st.lists(st.floats(-np.pi, np.pi), min_size=1, max_size=5),
    st.floats(0.0, 1.0),
    st.integers(0, 2**31),
)
def test_task_error_equals_the_numpy_definition(u: list[float], mu: float, seed: int) -> None:
    obj = GraspObject.with_friction(Cylinder(0.0508), mu)
    v = np.random.default_rng(seed).uniform(-0.05, 0.05, len(u))
    cs = obj.contacts(u, v)
    task = Task(robustness=np.ones(6), load=np.array([0, -1.0, 0, 0, 0, 0]), error="paper")
    # Where singular values (nearly) coincide, the basis within their span — hence the error
    # when a capability binds — is set by round-off on either path: not a comparison.
    sv = np.linalg.svd(cs.matrix, compute_uv=False)
    assume(np.all(np.abs(np.diff(sv)) > 1e-6 * sv[0]))
    ref = float(task_errors(cs.wrenches[None], task)[0])
    assert _task_error(cs.wrenches, task) == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_displacement_arrays_are_the_twelve_displacements() -> None:
    frame = Transform.from_xyz_rpy((0.01, -0.2, 0.05), (0.3, -0.2, 1.1))
    rotations, origins = displacement_arrays(frame, 0.002, 0.0174)
    for k, (_, moved) in enumerate(hand_displacements(frame, 0.002, 0.0174)):
        np.testing.assert_array_equal(rotations[k], moved.rotation)
        np.testing.assert_array_equal(origins[k], moved.translation)


def test_the_numpy_path_can_be_chosen() -> None:
    with kernels.using(False):
        assert kernels.backend() == "numpy"
    assert kernels.backend() == "compiled"


@given(
    st.lists(st.floats(-np.pi, np.pi), min_size=1, max_size=5),
    st.floats(0.1, 1.0),
    st.booleans(),
    st.lists(st.floats(0, 1), min_size=6, max_size=6),
    st.lists(st.floats(-1, 1), min_size=6, max_size=6),
    st.integers(0, 2**31),
    st.sampled_from(["distance", "paper"]),
)
def test_error_gradient_equals_the_numpy_definition(
    u: list[float],
    mu: float,
    sphere: bool,
    robustness: list[float],
    load: list[float],
    seed: int,
    error: str,
) -> None:
    """Any rank (the perturbation keeps the kept basis), fixed contacts at zero; either error
    (the paper's has a kernel of its own)."""
    from mansoc.domain.conditioning import error_gradient

    surface = Sphere(0.05) if sphere else Cylinder(0.0508)
    v = np.random.default_rng(seed).uniform(-0.04, 0.04, len(u))
    cs = GraspObject.with_friction(surface, mu).contacts(u, v)
    sv = np.linalg.svd(cs.matrix, compute_uv=False)
    assume(sv.size < 2 or np.all(np.abs(np.diff(sv)) > 1e-6 * sv[0]))  # a well-set basis
    task = Task(np.array(robustness), np.array(load), error=error)
    free = [i % 2 == 0 for i in range(len(u))]
    fast = error_gradient(cs, task, free)
    with kernels.using(False):
        ref = error_gradient(cs, task, free)
    scale = max(1.0, float(np.abs(ref).max()))
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-9 * scale)
    np.testing.assert_array_equal(fast[1::2], 0.0)


@given(st.integers(0, 2**31), st.sampled_from([0.0, 0.01, 0.05]))
def test_follow_contacts_equals_the_numpy_definition(
    finger: FingerModel, seed: int, gain: float
) -> None:
    """Postures across the joint ranges (some at a limit, some near the straight finger),
    targets up to 2 mm away: the same joints to the Newton tolerance, the same residuals."""
    from mansoc.domain.displacement import follow_contacts

    rng = np.random.default_rng(seed)
    lo, hi = finger.joint_min, finger.joint_max
    thetas = rng.uniform(lo, hi, (16, 4))
    thetas[0] = lo  # at the limits
    thetas[1] = np.clip(np.zeros(4), lo, hi)  # straight: near a singularity
    tips, _ = finger.tip_and_jacobian_many(thetas)
    targets = tips + rng.normal(0, 0.001, tips.shape)
    fast = follow_contacts(finger, thetas, targets, gain)
    with kernels.using(False):
        ref = follow_contacts(finger, thetas, targets, gain)
    assert np.isfinite(fast[0]).all()
    np.testing.assert_allclose(fast[0], ref[0], rtol=0, atol=1e-7)
    np.testing.assert_allclose(fast[1], ref[1], rtol=0, atol=1e-9)
    reached = ref[1] < 1e-8
    assert reached.sum() >= 8  # most rows reach their targets, or this says little
    np.testing.assert_array_equal(fast[1] < 1e-8, reached)


@given(
    st.lists(st.floats(-np.pi, np.pi), min_size=1, max_size=5),
    st.floats(0.0, 1.0),
    st.integers(0, 2**31),
)
def test_candidate_task_error_equals_the_definition_or_defers(
    u: list[float], mu: float, seed: int
) -> None:
    """Any rank: the kernel's error where the kept singular values are apart, else DECLINED (the
    numpy definition decides)."""
    obj = GraspObject.with_friction(Cylinder(0.0508), mu)
    v = np.random.default_rng(seed).uniform(-0.05, 0.05, len(u))
    cs = obj.contacts(u, v)
    task = Task(robustness=np.ones(6), load=np.array([0, -1.0, 0, 0, 0, 0]), error="paper")
    fast = _bindings.task_error(cs.wrenches, task.requirements(), RANK_TOLERANCE)
    ref = cs.evaluate(task).error
    sv = np.linalg.svd(cs.matrix, compute_uv=False)
    kept = sv[sv > RANK_TOLERANCE * sv[0]]
    if np.all(np.diff(kept) < -1.1e-3 * sv[0]):  # apart: the kernel must answer
        assert fast is not kernels.DECLINED
    if fast is not kernels.DECLINED:
        assert fast == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_candidate_task_error_defers_where_singular_values_coincide() -> None:
    """Three contacts 120° apart: the symmetry makes singular values coincide, and the basis
    within their span (hence a bound capability's error) is the SVD's choice."""
    obj = GraspObject.with_friction(Cylinder(0.0508), 0.5)
    triple = obj.contacts(np.radians([0, 120, 240]), [0.0, 0.0, 0.0])
    task = Task(robustness=np.ones(6), load=np.zeros(6), error="paper")
    assert (
        _bindings.task_error(triple.wrenches, task.requirements(), RANK_TOLERANCE)
        is kernels.DECLINED
    )
    antipodal = obj.contacts([0.0, np.pi], [0.0, 0.0])  # four singular values of 1
    assert (
        _bindings.task_error(antipodal.wrenches, task.requirements(), RANK_TOLERANCE)
        is kernels.DECLINED
    )
    pair = obj.contacts([0.0, 2.5], [0.01, -0.02])  # rank 5, apart: the SVD path answers
    error = _bindings.task_error(pair.wrenches, task.requirements(), RANK_TOLERANCE)
    assert error == pytest.approx(pair.evaluate(task).error, rel=1e-12)


@given(
    st.lists(st.floats(-4.0, 4.0), min_size=1, max_size=6),
    st.lists(st.floats(-1.5, 1.5), min_size=6, max_size=6),
    st.sampled_from([0.0, 0.3, 0.8]),
    st.booleans(),
    st.booleans(),
    st.lists(st.floats(-0.02, 0.02), min_size=3, max_size=3),
)
def test_site_wrenches_equal_the_numpy_definition(
    u: list[float],
    v: list[float],
    mu: float,
    sphere: bool,
    frictionless: bool,
    center: list[float],
) -> None:
    """Wrenches and derivative wrenches from the sites alone, as the frames and the contact
    model give them, on both surfaces and both contact models, about any torque centre."""
    from mansoc.domain.contact import Frictionless

    surface = Sphere(0.05) if sphere else Cylinder(0.0508)
    obj = dataclasses.replace(GraspObject.with_friction(surface, mu), center=np.array(center))
    if frictionless:
        obj = dataclasses.replace(obj, contact_model=Frictionless())
    cs = obj.contacts(u, v[: len(u)])
    sites = kernel_args.site_model(obj)
    assert sites is not None
    w, dwu, dwv = _bindings.surface_wrench_systems(sites, cs.u, cs.v, derivatives=True)
    alone, none_u, none_v = _bindings.surface_wrench_systems(sites, cs.u, cs.v)
    np.testing.assert_array_equal(alone, w)
    assert none_u.shape[0] == none_v.shape[0] == 0
    ref_u, ref_v = cs.wrench_derivatives
    for fast, ref in ((w, cs.wrenches), (dwu, ref_u), (dwv, ref_v)):
        np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-14)
    points, normals, metric = _bindings.surface_sites(sites, cs.u, cs.v)
    f = cs.frame
    np.testing.assert_allclose(points, f.p, rtol=0, atol=1e-15)
    np.testing.assert_allclose(normals, f.n, rtol=0, atol=1e-15)
    norms = np.stack([np.linalg.norm(f.p_u, axis=-1), np.linalg.norm(f.p_v, axis=-1)], axis=-1)
    np.testing.assert_allclose(metric, norms, rtol=0, atol=1e-15)
    task = Task(robustness=np.ones(6), load=np.array([0, -1.0, 0, 0, 0, 0]), error="paper")
    out = _bindings.surface_task_evaluation(sites, cs.u, cs.v, task.requirements(), RANK_TOLERANCE)
    if not isinstance(out, kernels.Declined):
        ev = cs.evaluate(task)
        assert out[0] == pytest.approx(ev.error, rel=1e-9, abs=1e-12)
        assert out[1] == ev.rank
        np.testing.assert_allclose(out[2], ev.residual_norms2, rtol=1e-9, atol=1e-12)


def test_task_report_is_the_evaluation() -> None:
    """The reported error, rank and residuals: the kernel's where the basis is well set, numpy's
    (exactly) where it defers."""
    from mansoc.domain.conditioning import task_report

    obj = GraspObject.with_friction(Cylinder(0.0508), 0.5)
    task = Task(robustness=np.ones(6), load=np.array([0, -1.0, 0, 0, 0, 0]))
    general = obj.contacts([0.3, 2.0, 4.1], [0.01, -0.02, 0.015])
    antipodal = obj.contacts([0.0, np.pi], [0.0, 0.0])  # coinciding singular values: numpy
    for cs, exact in ((general, False), (antipodal, True)):
        report, ev = task_report(cs, task), cs.evaluate(task)
        assert report.rank == ev.rank
        if exact:
            assert report.error == ev.error
            np.testing.assert_array_equal(report.residual_norms2, ev.residual_norms2)
        else:
            assert report.error == pytest.approx(ev.error, rel=1e-12)
            # Residuals met exactly are round-off (~1e-31) on either path.
            np.testing.assert_allclose(
                report.residual_norms2, ev.residual_norms2, rtol=1e-12, atol=1e-24
            )


def test_a_stale_kernel_cache_is_dropped(tmp_path: Path) -> None:
    """numba's cache watches only ``_compiled.py``; a newer ``nearest.py`` or ``arm.py`` (whose
    functions it compiles) must drop it, an older one must not."""
    import os

    from mansoc.domain._bindings import _SOURCES, _drop_stale_cache

    cache = tmp_path / "__pycache__"
    cache.mkdir()
    for name in _SOURCES:
        (tmp_path / name).write_text("")
        os.utime(tmp_path / name, (1000, 1000))
    files = [cache / "_compiled.f-1.py311.nbi", cache / "_compiled.f-1.py311.1.nbc"]
    other = cache / "elsewhere.f-1.py311.nbi"
    for f in (*files, other):
        f.write_text("")
        os.utime(f, (2000, 2000))
    _drop_stale_cache(tmp_path)
    assert all(f.exists() for f in files)  # up to date: kept
    os.utime(tmp_path / "nearest.py", (3000, 3000))
    _drop_stale_cache(tmp_path)
    assert not any(f.exists() for f in files)
    assert other.exists()  # another module's cache is not touched


@given(st.integers(0, 2**31))
def test_the_kernels_weighted_index_is_the_definition(finger: FingerModel, seed: int) -> None:
    """``_index`` (the null-space climb's objective) against ``W³ √det(J Jᵀ)`` from the
    finite-difference Jacobian and the weight written out: postures across the ranges."""
    rng = np.random.default_rng(seed)
    lo, hi = finger.joint_min, finger.joint_max
    args = kernel_args.FingerArrays.of(finger)
    links, a0, jmin, jmax, jnom = args.arguments()
    for th in rng.uniform(lo, hi, (8, 4)):
        h = 1e-6
        jac = np.stack(
            [(finger.fk(th + h * e) - finger.fk(th - h * e)) / (2 * h) for e in np.eye(4)], axis=1
        )
        s = float(np.sum(((th - finger.joint_nominal) / (hi - lo)) ** 2))
        w = (np.cos(np.pi * s) + 1.0) / 2.0 if s <= 1.0 else 0.0
        reference = w**3 * np.sqrt(max(np.linalg.det(jac @ jac.T), 0.0))
        got = _compiled._index(
            th, links, a0, jmin, jmax, jnom, np.empty(3), np.empty((3, 4)), np.empty((3, 3))
        )
        assert got == pytest.approx(reference, rel=1e-6, abs=1e-12)


@pytest.mark.parametrize("scale", [0.02, 1.0, 30.0])
@pytest.mark.parametrize(("seed", "n"), [(0, 5), (1, 5), (2, 2), (3, 2), (4, 3), (5, 1)])
def test_the_paper_errors_gradient_in_each_regime_is_the_numpy_definition(
    scale: float, seed: int, n: int
) -> None:
    """The paper's error gradient, kernel against numpy, on grasps of one, two, three and five
    contacts (rank 5 or less, with round-off singular values to drop, or 6) whose requirements
    are small, comparable and large against what the contacts can apply (each requirement's
    magnitude along a basis vector is then its capability, some of each or its own
    projection): every branch of the subgradient, and the turning basis, in use."""
    from mansoc.domain.conditioning import error_gradient

    rng = np.random.default_rng(seed)
    u = rng.uniform(-np.pi, np.pi, n)
    v = rng.uniform(-0.04, 0.04, n)
    cs = GraspObject.with_friction(Cylinder(0.0508), 0.4).contacts(u, v)
    sv = np.linalg.svd(cs.matrix, compute_uv=False)
    kept = sv[sv > RANK_TOLERANCE * sv[0]]
    assert np.all(np.abs(np.diff(kept)) > 1e-6 * sv[0])  # a well-set basis
    task = Task(scale * rng.uniform(0, 1, 6), scale * rng.uniform(-1, 1, 6), error="paper")
    free = [i % 3 != 1 for i in range(n)]
    fast = error_gradient(cs, task, free)
    with kernels.using(False):
        ref = error_gradient(cs, task, free)
    assert np.abs(ref).max() > 0
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-9 * max(1.0, float(np.abs(ref).max())))


@pytest.mark.parametrize("scale", [1.0, 3.0])
@pytest.mark.parametrize(("seed", "n"), [(5, 1), (0, 2), (1, 3), (2, 4), (3, 6), (4, 6)])
def test_the_distance_errors_tie_break_and_its_gradient_are_the_numpy_definition(
    scale: float, seed: int, n: int
) -> None:
    """A line-search candidate's scores (the distance error and its tie-break Σ_T max(|T − Π_C(T)|
    − MET, 0)) and the tie-break's gradient, kernel against numpy, on grasps that leave some
    requirements out of reach and meet others."""
    from mansoc.domain.conditioning import _candidate_scores, error_gradient

    rng = np.random.default_rng(seed)
    u = rng.uniform(-np.pi, np.pi, n)
    v = rng.uniform(-0.04, 0.04, n)
    cs = GraspObject.with_friction(Cylinder(0.0508), 0.5).contacts(u, v)
    task = Task(scale * rng.uniform(0, 1, 6), scale * rng.uniform(-1, 1, 6))
    free = [i % 2 == 0 for i in range(n)]
    fast = _candidate_scores(cs, task)
    grad = error_gradient(cs, task, free, spread=True)
    with kernels.using(False):
        ref = _candidate_scores(cs, task)
        ref_grad = error_gradient(cs, task, free, spread=True)
    assert ref[1] > 0
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-12)
    assert np.abs(ref_grad).max() > 0
    np.testing.assert_allclose(grad, ref_grad, rtol=0, atol=1e-7 * float(np.abs(ref_grad).max()))


# The kernels' private pieces, each against its definition on inputs chosen to sit on either
# side of its thresholds: the public comparisons above pass through them on grasps whose
# spectra rarely come near a threshold, and a path that only chooses between two computations
# of one value is checked here by the path it takes.


def _orthogonal(n: int, rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(n, n)))
    return np.asarray(q * np.sign(np.diag(r)))


def _system(sv: list[float], n: int = 8, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A wrench matrix ``W`` ``(6, n)`` with the singular values ``sv`` and its left singular
    vectors."""
    rng = np.random.default_rng(seed)
    u, v = _orthogonal(6, rng), _orthogonal(n, rng)
    r = len(sv)
    return u[:, :r] @ np.diag(sv) @ v[:r], u


def _wrenches(w_mat: np.ndarray, m: int = 4) -> np.ndarray:
    """``W`` ``(6, k·m)`` as contact wrenches ``(k, 6, m)``."""
    return np.ascontiguousarray(w_mat.reshape(6, -1, m).transpose(1, 0, 2))


@given(st.lists(st.floats(-2.0, 2.0), min_size=9, max_size=9), st.floats(0.01, 1.0))
def test_cholesky_factors_a_positive_definite_matrix(entries: list[float], shift: float) -> None:
    a = np.reshape(entries, (3, 3)) @ np.reshape(entries, (3, 3)).T + shift * np.eye(3)
    low = np.zeros((3, 3))
    assert _compiled._cholesky(a, low)
    np.testing.assert_allclose(low, np.linalg.cholesky(a), rtol=0, atol=1e-9 * np.abs(a).max())


@pytest.mark.parametrize(
    ("a", "ok"),
    [
        (np.diag([0.25, 0.5, 0.75]), True),  # pivots under 1 are pivots
        (np.diag([0.0, 1.0, 1.0]), False),
        (np.diag([-1.0, 1.0, 1.0]), False),
        (np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), False),  # d1 = -3
        (np.array([[1.0, 0.0, 2.0], [0.0, 1.0, 0.0], [2.0, 0.0, 1.0]]), False),  # d2 = -3
    ],
)
def test_cholesky_refuses_only_a_pivot_that_is_not_positive(a: np.ndarray, ok: bool) -> None:
    low = np.zeros((3, 3))
    assert _compiled._cholesky(a, low) is ok
    if ok:
        np.testing.assert_allclose(low, np.sqrt(a), rtol=0, atol=1e-15)


@given(
    st.integers(0, 2**31),
    st.sampled_from([3, 2, 1]),  # J's rank: full, or singular (the floored eigenvalues)
)
def test_radii_are_the_velocity_ellipsoids(seed: int, rank: int) -> None:
    """``1 / √(f̂ᵀ A⁻¹ f̂)``, ``A = R J Jᵀ Rᵀ``, from a solve where ``A`` is well conditioned
    and from its eigenvalues floored at 1e-16 where it is not."""
    rng = np.random.default_rng(seed)
    jac = rng.uniform(-0.1, 0.1, (3, rank)) @ rng.uniform(-1.0, 1.0, (rank, 4))
    rot = _orthogonal(3, rng)
    unit = rng.normal(size=(5, 3))
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    radius = np.empty(5)
    _compiled._radii(jac @ jac.T, rot, unit, radius)
    a = rot @ jac @ jac.T @ rot.T
    lam, vec = np.linalg.eigh(a)
    if lam[0] > 1e-6 * lam[-1]:
        ref = 1.0 / np.sqrt(np.einsum("ci,ci->c", unit, np.linalg.solve(a, unit.T).T))
    else:
        ref = 1.0 / np.sqrt(((unit @ vec) ** 2 / np.maximum(lam, 1e-16)).sum(axis=1))
    np.testing.assert_allclose(radius, ref, rtol=1e-6)


def test_gram_singular_values_are_the_svds_where_well_set() -> None:
    w_mat, u = _system([3.0, 2.5, 2.0, 1.5, 1.2, 1.0])
    ok, got_u, got_sv = _compiled._gram_singular(w_mat)
    assert ok
    np.testing.assert_allclose(got_sv, [3.0, 2.5, 2.0, 1.5, 1.2, 1.0], rtol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(got_u * u, axis=0)), 1.0, rtol=0, atol=1e-10)


@pytest.mark.parametrize(
    ("lam", "ok"),
    [
        ([1.0, 1.44, 2.25, 4.0, 4.0, 9.0], False),  # two singular values coincide
        ([1.0, 1.5, 2.0, 2.0 + 5e-6, 4.0, 9.0], False),  # apart by less than 1e-6 λ_max
        ([0.05, 1.0, 2.0, 3.0, 4.0, 9.0], False),  # σ_min / σ_max under 0.1
        ([0.2, 1.0, 2.0, 3.0, 4.0, 9.0], True),
    ],
)
def test_gram_path_takes_only_a_well_set_system(lam: list[float], ok: bool) -> None:
    w_mat, _ = _system(list(np.sqrt(lam[::-1])))
    got, _, sv = _compiled._gram_singular(w_mat)
    assert got is ok
    if ok:
        np.testing.assert_allclose(sv**2, lam[::-1], rtol=1e-12)


def test_gram_path_needs_six_columns() -> None:
    assert not _compiled._gram_singular(_system([3.0, 2.0, 1.5, 1.0, 0.5], n=5)[0])[0]


_PAPER = Task(robustness=np.ones(6), load=np.array([0.2, -1.0, 0.3, 0.0, 0.05, 0.0]), error="paper")


@pytest.mark.parametrize(
    ("sv", "m", "rank"),
    [
        ([100.0, 1.0, 0.5, 0.2, 0.1, 5e-8], 4, 5),  # 5e-8 is under 1e-9 σ_max: dropped
        ([2.0, 1.0, 0.5, 0.2, 0.1, 5e-8], 4, 6),  # ... and over it here
        ([], 1, 1),  # one column
    ],
)
def test_the_evaluation_outside_the_gram_path_is_the_definition(
    sv: list[float], m: int, rank: int
) -> None:
    if m == 1:
        w_mat = np.random.default_rng(3).normal(size=(6, 1))
        w_mat *= 0.8 / np.linalg.norm(w_mat)  # σ_max under 1: the scale is no threshold
    else:
        w_mat, _ = _system(sv, seed=3)
    w = _wrenches(w_mat, m)
    error, got_rank, norms = _compiled.task_evaluation_well_set(
        w, _PAPER.requirements(), RANK_TOLERANCE
    )
    ref = evaluate_task(w, _PAPER)
    assert got_rank == ref.rank == rank
    assert error == pytest.approx(ref.error, rel=1e-9)
    np.testing.assert_allclose(norms, ref.residual_norms2, rtol=1e-9, atol=1e-12)
    assert _compiled._rank(w_mat, RANK_TOLERANCE) == rank


@pytest.mark.parametrize(
    "sv",
    [
        [10.0, 1.0 + 5e-6, 1.0, 0.5, 0.2, 1e-3],  # apart by under 1e-6 σ_max, not 1e-6 σ_1
        [10.0, 2.0, 1.0, 1.0 + 1e-9, 0.2, 0.0],  # ... nor 1e-6 σ_min
    ],
)
def test_the_evaluation_defers_where_kept_singular_values_nearly_coincide(sv: list[float]) -> None:
    w_mat, _ = _system(sv)
    error, _, _ = _compiled.task_evaluation_well_set(
        _wrenches(w_mat), _PAPER.requirements(), RANK_TOLERANCE
    )
    assert np.isnan(error)


def test_the_evaluation_of_no_wrench_defers() -> None:
    """W = 0 has no basis: the numpy definition answers (the error Σ_T |T|², rank 0)."""
    w = np.zeros((2, 6, 4))
    assert np.isnan(_compiled.task_evaluation_well_set(w, _PAPER.requirements(), 1e-9)[0])
    assert _compiled._rank(np.zeros((6, 8)), RANK_TOLERANCE) == 0
    assert _compiled._rank(np.zeros((6, 0)), RANK_TOLERANCE) == 0


def test_the_kept_basis_is_the_wrench_basis() -> None:
    sv = np.array([100.0, 1.0, 0.5, 0.2, 0.1, 5e-8])
    u = _orthogonal(6, np.random.default_rng(7))
    lam, basis, lam_kept = _compiled._kept_basis(u, sv, RANK_TOLERANCE)
    np.testing.assert_array_equal(lam, sv**2)
    np.testing.assert_array_equal(basis, u[:, :5])
    np.testing.assert_array_equal(lam_kept, sv[:5] ** 2)


def test_the_kernels_joint_limit_weight_is_the_fingers(finger: FingerModel) -> None:
    """Across the ranges and past them (strain s up to ~3), where the weight is 0 for s > 1."""
    rng = np.random.default_rng(11)
    lo, hi, nominal = finger.joint_min, finger.joint_max, finger.joint_nominal
    thetas = nominal + rng.uniform(-1.0, 1.0, (400, 4)) * (hi - lo)
    strain = np.sum(((thetas - nominal) / (hi - lo)) ** 2, axis=1)
    assert np.any(strain < 1.0)
    assert np.any((strain > 1.0) & (strain < 2.0))
    got = [_compiled._weight(th, lo, hi, nominal) for th in thetas]
    np.testing.assert_allclose(got, finger.joint_limit_weight(thetas), rtol=0, atol=1e-15)


def _seed(reachable: dict[tuple[int, ...], float], p: tuple[float, ...]) -> tuple[int, ...]:
    grid = np.zeros((3, 3, 3))
    for ijk, v in reachable.items():
        grid[ijk] = v
    return tuple(_compiled._seed_bin(np.array(p), np.zeros(3), 1.0, grid, 1.0))


def test_the_seed_bin_is_the_nearest_reachable_of_the_27_around_the_point() -> None:
    # No bin past the grid's faces is looked at (a negative index would wrap round to the far
    # face in numpy), and the face bins are.
    for axis in range(3):
        far, here = [1, 1, 1], [1.0, 1.0, 1.0]
        far[axis], here[axis] = 2, 0.0
        assert _seed({tuple(far): 0.5}, tuple(here)) == (-1, -1, -1)
        near = [1, 1, 1]
        near[axis] = 0
        assert _seed({tuple(near): 0.5}, tuple(here)) == tuple(near)
    # The nearest wins; between equally near ones, the larger index.
    assert _seed({(0, 1, 1): 0.9, (1, 1, 1): 0.1, (2, 1, 1): 0.7}, (1.0, 1.0, 1.0)) == (1, 1, 1)
    assert _seed({(0, 1, 1): 0.2, (2, 1, 1): 0.7}, (1.0, 1.0, 1.0)) == (2, 1, 1)
    assert _seed({(0, 1, 1): 0.7, (2, 1, 1): 0.2}, (1.0, 1.0, 1.0)) == (0, 1, 1)
    assert _seed({}, (1.0, 1.0, 1.0)) == (-1, -1, -1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_paper_errors_gradient_of_a_load_alone_is_the_numpy_definition(seed: int) -> None:
    """One requirement (a load, no robustness): the kernel's early return is for none."""
    from mansoc.domain.conditioning import error_gradient

    rng = np.random.default_rng(seed)
    cs = GraspObject.with_friction(Cylinder(0.0508), 0.4).contacts(
        rng.uniform(-np.pi, np.pi, 3), rng.uniform(-0.04, 0.04, 3)
    )
    task = Task(np.zeros(6), rng.uniform(-2, 2, 6), error="paper")
    assert task.requirements().shape[0] == 1
    fast = error_gradient(cs, task, [True, False, True])
    with kernels.using(False):
        ref = error_gradient(cs, task, [True, False, True])
    assert np.abs(ref).max() > 0
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-9 * max(1.0, float(np.abs(ref).max())))


@pytest.mark.parametrize(
    "surface",
    [Cylinder(0.0508, length=0.05), Sphere(0.0508), None],
    ids=["finite", "sphere", "none"],
)
def test_the_kernels_link_clearance_is_the_numpy_definition(
    hand: Hand, surface: Surface | None
) -> None:
    """The clearance itself, not only its sign: each reaching row's least signed distance of the
    links to the surface (outside a finite cylinder, past its caps, included); inf for every row
    without a surface."""
    from mansoc.domain.reach import reach_group

    spec = hand.model.finger("index")
    _, rot, shift, points = _rows(hand, 300, 6)
    rot, shift = np.einsum("nij,jk->nik", rot, spec.mount.rotation), shift  # any base frames
    out = {}
    for fast in (True, False):
        with kernels.using(fast):
            out[fast] = reach_group(
                rot, shift, points, hand.workspaces["index"], spec.model, surface
            )
    ok = out[False].reachable
    np.testing.assert_array_equal(out[True].reachable, ok)
    assert ok.sum() > 10
    if surface is None:
        assert np.all(out[True].clearance == np.inf)
        return
    assert np.any(out[False].clearance[ok] > 0)
    np.testing.assert_allclose(out[True].clearance[ok], out[False].clearance[ok], rtol=0, atol=1e-7)


def _noisy_sphere(level: int, noise: float, seed: int) -> MeshSurface:
    ico = trimesh.creation.icosphere(level, radius=0.05)
    rng = np.random.default_rng(seed)
    v = ico.vertices * (1 + noise * rng.standard_normal((len(ico.vertices), 1)))
    return MeshSurface.from_arrays(v, ico.faces)


BOX = MeshSurface.from_arrays(
    *(lambda m: (m.vertices, m.faces))(trimesh.creation.box((0.06, 0.04, 0.1)))
)


@settings(max_examples=40, deadline=None)
@given(
    st.integers(1, 3),
    st.floats(0.0, 0.03),
    st.integers(0, 2**16),
    st.floats(-0.2, 0.2),
    st.floats(-0.2, 0.2),
    st.sampled_from([-1.0, 0.0, 0.004]),
    st.booleans(),
)
def test_the_compiled_walk_is_the_definition(
    level: int, noise: float, seed: int, du: float, dv: float, beyond: float, box: bool
) -> None:
    """Face by face, bit for bit: the same faces, the same barycentric point, the same crease
    crossed (a box's creases, a noisy sphere's none), walks that go round several times."""
    s = BOX if box else _noisy_sphere(level, noise, seed)
    rng = np.random.default_rng(seed)
    face = int(rng.integers(len(s.faces)))
    b = tuple(float(x) for x in rng.dirichlet([1.0, 1.0, 1.0]))
    norm = math.hypot(du, dv)
    assume(norm > 1e-9)
    t1, t2 = s.walk_tables.edge_unit[face, 0], s.walk_tables.edge_out[face, 0]
    d = (du * t1 + dv * t2) / norm
    args = (s.walk_tables, s.neighbours, face, (d[0], d[1], d[2]), b, norm, beyond)
    assert walk_faces(*args) == walk_faces.definition(*args)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 3), st.floats(0.0, 0.03), st.integers(0, 2**16), st.booleans())
def test_the_compiled_mesh_frames_are_the_definition(
    level: int, noise: float, seed: int, box: bool
) -> None:
    """Every field of the frames (point, normal, tangents and their derivatives), bit for bit."""
    s = BOX if box else _noisy_sphere(level, noise, seed)
    rng = np.random.default_rng(seed)
    faces = rng.integers(len(s.faces), size=6)
    b = rng.dirichlet([1.0, 1.0, 1.0], size=6)
    got, want = frames_of_rows(s, faces, b), frames_of_rows.definition(s, faces, b)
    for name in SurfaceFrame.__dataclass_fields__:
        assert np.array_equal(getattr(got, name), getattr(want, name)), name


@settings(max_examples=40, deadline=None)
@given(
    st.integers(1, 3),
    st.floats(0.0, 0.03),
    st.integers(0, 2**16),
    st.floats(-0.2, 0.2),
    st.floats(-0.2, 0.2),
    st.sampled_from([-1.0, 0.004]),
    st.booleans(),
)
def test_the_compiled_walk_from_a_point_is_the_definition(
    level: int, noise: float, seed: int, du: float, dv: float, beyond: float, box: bool
) -> None:
    """The step's direction in the local frame, projected onto the face, then the walk: the
    same end, bit for bit (a null step included: it does not move)."""
    s = BOX if box else _noisy_sphere(level, noise, seed)
    rng = np.random.default_rng(seed)
    face = int(rng.integers(len(s.faces)))
    b = tuple(float(x) for x in rng.dirichlet([1.0, 1.0, 1.0]))
    args = (s, face, b, du, dv, beyond)
    assert walk_from(*args) == walk_from.definition(*args)
    assert walk_from(s, face, b, 0.0, 0.0, beyond) == (False, face, b, True, False)


@given(
    st.integers(1, 6),
    st.integers(1, 9),
    st.integers(0, 2**16),
    st.floats(1e-3, 1.0),
)
def test_the_compiled_wrenches_of_forces_are_the_definition(
    k: int, m: int, seed: int, torque_scale: float
) -> None:
    """``[f ; (p − c) × f / ρ]``, bit for bit; shapes the kernel does not take are declined."""
    rng = np.random.default_rng(seed)
    forces, points, center = rng.normal(size=(k, m, 3)), rng.normal(size=(k, 3)), rng.normal(size=3)
    got = wrenches_of_forces(forces, points, torque_scale, center)
    assert np.array_equal(got, wrenches_of_forces.definition(forces, points, torque_scale, center))
    one = wrenches_of_forces(forces[0], points[0], torque_scale, center)  # (m, 3) at a point
    assert np.array_equal(one, got[0])
