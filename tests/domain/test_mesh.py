"""Triangle meshes as surfaces: frames against the analytic cylinder's, walks that stay on the
surface and cross edges, interpolated normals and their exact derivatives, sharp creases."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import example, given, settings
from hypothesis import strategies as st

from mansoc.domain.conditioning import migrate, task_report
from mansoc.domain.contact import contact_wrenches
from mansoc.domain.grasp import ContactSystem, GraspObject
from mansoc.domain.mesh import (
    MeshContactSystem,
    MeshPoint,
    MeshSurface,
    frame_at,
    frames_at,
    mesh_contacts,
    mesh_object,
    walk,
    walk_across,
)
from mansoc.domain.objects import Cylinder
from mansoc.domain.task import Task, evaluate_task
from mansoc.errors import ModelError

R, L = 0.0508, 0.3
SECTIONS = 256
CYLINDER = MeshSurface.from_arrays(
    *(lambda m: (m.vertices, m.faces))(trimesh.creation.cylinder(R, L, sections=SECTIONS))
)
PERIMETER = SECTIONS * 2 * R * math.sin(math.pi / SECTIONS)  # of the 256-gon


def _noisy_sphere(level: int, noise: float, seed: int) -> MeshSurface:
    ico = trimesh.creation.icosphere(level, radius=0.05)
    rng = np.random.default_rng(seed)
    v = ico.vertices * (1 + noise * rng.standard_normal((len(ico.vertices), 1)))
    return MeshSurface.from_arrays(v, ico.faces)


def test_the_mesh_cylinders_frame_is_the_analytic_one() -> None:
    exact = Cylinder(R, length=L)
    for u_deg, v in ((0.0, 0.01), (37.0, -0.1), (200.0, 0.12)):
        u = math.radians(u_deg)
        on = exact.frame(u, v)
        at = CYLINDER.closest([on.p])[0]
        f = frame_at(CYLINDER, at)
        # Lifted onto the circle (the face is up to 3.8 µm inside it); closest() takes the
        # nearest face point, a few nm round the circle from the radial one.
        np.testing.assert_allclose(f.p, on.p, atol=2e-8)
        np.testing.assert_allclose(f.n, on.n, atol=2e-3)
        np.testing.assert_allclose(f.t1, on.t1, atol=2e-3)
        np.testing.assert_allclose(f.t2, on.t2, atol=1e-12)
        np.testing.assert_allclose(f.n_u, on.n_u / R, rtol=2e-3, atol=1e-9)  # per metre
        np.testing.assert_allclose(f.n_v, 0.0, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 2 * math.pi), st.floats(-0.14, 0.14))
@example(0.0, 0.03125)  # at a vertex
def test_contact_points_are_lifted_onto_the_circle_beside_their_normals(u: float, z: float) -> None:
    """On the side of the 256-gon a contact's point is within a nanometre of the circle — the
    flat face is up to 3.8 µm inside it — and in the meridian plane of its normal, so the
    normal force has no moment about the axis (what would make the error ripple face to face)."""
    at = CYLINDER.closest([[R * math.cos(u), R * math.sin(u), z]])[0]
    f = frame_at(CYLINDER, at)
    assert abs(math.hypot(f.p[0], f.p[1]) - R) < 1e-9
    assert abs(f.p[0] * f.n[1] - f.p[1] * f.n[0]) < 1e-15
    assert f.p[2] == pytest.approx(z, abs=1e-12)
    flat = CYLINDER.point(at)
    # 0 at a vertex, where the mesh's own vertex may sit a round-off outside the circle.
    assert -1e-15 <= math.hypot(f.p[0], f.p[1]) - math.hypot(flat[0], flat[1]) <= 3.9e-6


def test_a_flat_face_is_not_lifted() -> None:
    box = trimesh.creation.box((0.1, 0.06, 0.04))
    s = MeshSurface.from_arrays(box.vertices, box.faces)
    for face in range(len(s.faces)):
        at = MeshPoint(face, (0.2, 0.3, 0.5))
        f = frame_at(s, at)
        np.testing.assert_array_equal(f.p, frames_at(s, [at]).p[0])
        np.testing.assert_allclose(f.p, s.point(at), atol=1e-17)


def test_the_cylinder_is_closed_and_rho_is_its_radius() -> None:
    assert CYLINDER.watertight
    assert (CYLINDER.neighbours >= 0).all()
    for face, row in enumerate(CYLINDER.neighbours):  # every neighbour names this face back
        for other in row:
            assert face in CYLINDER.neighbours[other]
    assert CYLINDER.torque_scale == pytest.approx(R, rel=1e-4)


def test_a_walk_round_the_cylinder_comes_back() -> None:
    start = CYLINDER.closest([[R, 0.0, 0.01]])[0]
    p0 = CYLINDER.point(start)
    quarter = CYLINDER.point(walk(CYLINDER, start, PERIMETER / 4, 0.0))
    np.testing.assert_allclose(quarter, [0.0, R, 0.01], atol=1e-9)
    back = CYLINDER.point(walk(CYLINDER, start, PERIMETER, 0.0))
    np.testing.assert_allclose(back, p0, atol=1e-9)
    up = CYLINDER.point(walk(CYLINDER, start, 0.0, 0.05))
    np.testing.assert_allclose(up, p0 + np.array([0.0, 0.0, 0.05]), atol=1e-12)


def test_a_walk_over_the_rim_goes_onto_the_cap_and_its_normal_jumps() -> None:
    start = CYLINDER.closest([[R, 0.0, 0.01]])[0]
    over = walk(CYLINDER, start, 0.0, 0.2)  # 0.14 m to the rim, 0.06 m across the cap
    np.testing.assert_allclose(CYLINDER.point(over), [R - 0.06, 0.0, L / 2], atol=1e-3)
    np.testing.assert_allclose(frame_at(CYLINDER, over).n, [0.0, 0.0, -1.0], atol=1e-12)
    # Just below the rim the normal is still the side's: the crease is not blended.
    below = walk(CYLINDER, start, 0.0, L / 2 - 0.01 - 1e-4)
    np.testing.assert_allclose(frame_at(CYLINDER, below).n, [-1.0, 0.0, 0.0], atol=2e-3)


def test_a_box_keeps_its_faces_flat() -> None:
    box = trimesh.creation.box((0.1, 0.06, 0.04))
    s = MeshSurface.from_arrays(box.vertices, box.faces)
    assert s.torque_scale == pytest.approx(0.02)
    for face in range(len(s.faces)):
        for corner in s.corner_normals[face]:
            np.testing.assert_allclose(corner, s.face_normals[face], atol=1e-12)
    start = s.closest([[0.05, 0.0, 0.0]])[0]  # the +x face's centre
    np.testing.assert_allclose(frame_at(s, start).n, [-1.0, 0.0, 0.0], atol=1e-12)
    around = walk(s, start, 0.0, 0.03)  # 0.02 up to the edge, 0.01 onto the top face
    np.testing.assert_allclose(s.point(around), [0.04, 0.0, 0.02], atol=1e-12)
    np.testing.assert_allclose(frame_at(s, around).n, [0.0, 0.0, -1.0], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-0.12, 0.12), min_size=3, max_size=3))
def test_closest_is_the_nearest_surface_point(q: list[float]) -> None:
    """Off a box, beside an edge or a corner too, ``closest`` gives the nearest point of the
    surface (the box's exact distance), not the nearest point of its face's plane."""
    s = MeshSurface.from_arrays(
        *(lambda m: (m.vertices, m.faces))(trimesh.creation.box((0.1, 0.06, 0.04)))
    )
    x = np.array(q)
    half = np.array([0.05, 0.03, 0.02])
    outside = np.linalg.norm(np.maximum(np.abs(x) - half, 0.0))
    inside = float(np.min(half - np.abs(x)))
    exact = outside if outside > 0 else inside
    at = s.closest([x])[0]
    assert np.linalg.norm(s.point(at) - x) == pytest.approx(exact, abs=1e-12)
    assert min(at.bary) >= 0.0


@settings(max_examples=25, deadline=None)
@given(
    st.integers(1, 3),
    st.floats(0.0, 0.03),
    st.integers(0, 2**16),
    st.lists(st.floats(-0.15, 0.15), min_size=2, max_size=2),
)
def test_walks_stay_on_the_surface(level: int, noise: float, seed: int, step: list[float]) -> None:
    s = _noisy_sphere(level, noise, seed)
    rng = np.random.default_rng(seed)
    at = MeshPoint(int(rng.integers(len(s.faces))), tuple(rng.dirichlet([1.0, 1.0, 1.0])))
    end = walk(s, at, step[0], step[1])
    assert min(end.bary) >= 0.0
    assert sum(end.bary) == pytest.approx(1.0, abs=1e-12)
    gap = abs(float(s.signed_distance([s.point(end)])[0]))
    assert gap < 1e-9 * s.size
    # A geodesic is no longer than the step; on a near-sphere it is near a great circle's arc.
    moved = float(np.linalg.norm(s.point(end) - s.point(at)))
    assert moved <= math.hypot(*step) + 1e-12


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 3), st.floats(0.0, 0.03), st.integers(0, 2**16))
def test_normals_are_unit_inward_and_their_derivatives_exact(
    level: int, noise: float, seed: int
) -> None:
    s = _noisy_sphere(level, noise, seed)
    rng = np.random.default_rng(seed)
    face = int(rng.integers(len(s.faces)))
    b = 0.2 + 0.6 * rng.dirichlet([2.0, 2.0, 2.0])  # inside the face, away from its edges
    b /= b.sum()
    at = MeshPoint(face, (float(b[0]), float(b[1]), float(b[2])))
    f = frame_at(s, at)
    for v in (f.n, f.t1, f.t2):
        assert float(np.linalg.norm(v)) == pytest.approx(1.0, abs=1e-12)
    assert abs(float(f.n @ f.t1)) < 1e-12
    assert abs(float(f.n @ f.t2)) < 1e-12
    assert float(f.n @ s.face_normals[face]) < 0.0  # into the object
    assert float(f.n @ f.p) < 0.0  # a near-sphere about the origin: inward is toward it
    h = 1e-6 * s.size
    for t, n_d, p_d in ((f.t1, f.n_u, f.p_u), (f.t2, f.n_v, f.p_v)):
        rate = _rate(s, face, _in_face(s, face, t))  # a step in u (v) moves the face point so
        moved = [frame_at(s, MeshPoint(face, tuple((b + k * h * rate).tolist()))) for k in (1, -1)]
        np.testing.assert_allclose((moved[0].n - moved[1].n) / (2 * h), n_d, rtol=1e-5, atol=1e-5)
        # … and the contact point, lifted onto the smooth surface, at the rate p_u (p_v).
        np.testing.assert_allclose((moved[0].p - moved[1].p) / (2 * h), p_d, atol=1e-6)


@pytest.mark.parametrize(
    ("vertices", "faces", "message"),
    [
        (np.zeros((3, 3)), np.zeros((0, 3), dtype=int), "at least one face"),
        ([[0, 0, 0], [1, 0, 0], [0, math.nan, 0]], [[0, 1, 2]], "finite"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]], "index"),
    ],
)
def test_bad_arrays_are_refused(vertices: object, faces: object, message: str) -> None:
    with pytest.raises(ModelError, match=message):
        MeshSurface.from_arrays(vertices, faces)  # type: ignore[arg-type]


def test_the_protocols_frame_and_its_tangent_derivatives() -> None:
    """frames_at gives the surface protocol's SurfaceFrame; the tangents' derivatives match
    central differences along the local coordinates (a noisy sphere, inside a face)."""
    s = _noisy_sphere(2, 0.02, 7)
    rng = np.random.default_rng(7)
    for _ in range(20):
        face = int(rng.integers(len(s.faces)))
        b = 0.2 + 0.6 * rng.dirichlet([2.0, 2.0, 2.0])
        b /= b.sum()
        at = MeshPoint(face, (float(b[0]), float(b[1]), float(b[2])))
        f = frame_at(s, at)
        h = 1e-6 * s.size
        for t, t1_d, t2_d in ((f.t1, f.t1_u, f.t2_u), (f.t2, f.t1_v, f.t2_v)):
            rate = _rate(s, face, _in_face(s, face, t))
            moved = [
                frame_at(s, MeshPoint(face, tuple((b + k * h * rate).tolist()))) for k in (1, -1)
            ]
            np.testing.assert_allclose((moved[0].t1 - moved[1].t1) / (2 * h), t1_d, atol=1e-4)
            np.testing.assert_allclose((moved[0].t2 - moved[1].t2) / (2 * h), t2_d, atol=1e-4)
    stacked = frames_at(s, [MeshPoint(0, (1 / 3, 1 / 3, 1 / 3)), MeshPoint(5, (0.5, 0.25, 0.25))])
    assert stacked.p.shape == stacked.t2_v.shape == (2, 3)
    np.testing.assert_array_equal(stacked.n[1], frame_at(s, MeshPoint(5, (0.5, 0.25, 0.25))).n)


def _in_face(s: MeshSurface, face: int, d: np.ndarray) -> np.ndarray:
    fn = s.face_normals[face]
    return np.asarray(d - (d @ fn) * fn)


def _rate(s: MeshSurface, face: int, d: np.ndarray) -> np.ndarray:
    tri = s.triangle(face)
    e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
    g = np.array([[e1 @ e1, e1 @ e2], [e1 @ e2, e2 @ e2]])
    sol = np.linalg.solve(g, np.array([d @ e1, d @ e2]))
    return np.array([-sol.sum(), sol[0], sol[1]])


def test_an_antipodal_pair_on_a_box_scores_the_analytic_error() -> None:
    """Opposite faces of a box, unit robustness on every axis: the pair cannot resist a torque
    about the line joining it — rank 5, error 2.0 (the ±tx requirements) — as on the cylinder;
    the wrenches are the contact model's, from the mesh's frames, with the box's ρ."""
    box = trimesh.creation.box((0.08, 0.06, 0.05))
    s = MeshSurface.from_arrays(box.vertices, box.faces)
    at = s.closest([[0.04, 0.0, 0.0], [-0.04, 0.0, 0.0]])
    frame = frames_at(s, at)
    obj = GraspObject.with_friction(Cylinder(R), 0.5)  # its contact model: μ = 0.5, 5 columns
    w = contact_wrenches(frame, obj.contact_model, s.torque_scale)
    ev = evaluate_task(w, Task.uniform(1.0))
    assert ev.rank == 5
    assert ev.error == pytest.approx(2.0, abs=1e-9)
    # The mesh cylinder's pair at u = 0° and 180° gives the analytic cylinder's wrenches.
    pair = CYLINDER.closest([[R, 0.0, 0.0], [-R, 0.0, 0.0]])
    mesh_w = contact_wrenches(frames_at(CYLINDER, pair), obj.contact_model, CYLINDER.torque_scale)
    exact = obj.contacts([0.0, math.pi], [0.0, 0.0]).wrenches
    np.testing.assert_allclose(mesh_w, exact, atol=1e-3)


def test_the_object_prerogative_migrates_over_the_mesh_cylinder() -> None:
    """fig5 on the 256-segment mesh cylinder: one contact fixed at u = 0, the other started at
    60° and 2 cm up migrates (the Object Prerogative's own step, walked over the mesh) to the
    antipodal site, error 2.0 — where and as the analytic cylinder's does."""
    task = Task.uniform(1.0)
    starts = [(0.0, 0.0), (math.radians(60.0), 0.02)]

    def condition(cs: ContactSystem) -> tuple[ContactSystem, float, float]:
        first = task_report(cs, task).error
        for _ in range(200):
            step = migrate(cs, task, [False, True], max_step=0.004)
            if not step.improved:
                break
            cs = step.contacts
        return cs, first, step.error

    obj = mesh_object(CYLINDER, 0.5)
    sites = [[R * math.cos(u), R * math.sin(u), v] for u, v in starts]
    mesh_cs, mesh_first, mesh_last = condition(mesh_contacts(obj, CYLINDER.closest(sites)))
    exact = GraspObject.with_friction(Cylinder(R), 0.5)
    _, first, last = condition(exact.contacts([u for u, _ in starts], [v for _, v in starts]))
    assert mesh_first == pytest.approx(first, rel=1e-3)
    assert mesh_last == pytest.approx(last, rel=1e-2)
    assert mesh_last == pytest.approx(2.0, abs=1e-6)
    p = mesh_cs.frame.p
    np.testing.assert_allclose(p[0], [R, 0.0, 0.0], atol=1e-4)  # the fixed one did not move
    np.testing.assert_allclose(p[1], [-R, 0.0, 0.0], atol=2e-4)  # the other one is antipodal
    assert isinstance(mesh_cs, MeshContactSystem)


def test_a_mesh_contact_system_moves_by_walking() -> None:
    obj = mesh_object(CYLINDER, 0.5)
    cs = mesh_contacts(obj, CYLINDER.closest([[R, 0.0, 0.0], [-R, 0.0, 0.0]]))
    moved = cs.moved([0.0, 0.0], [0.01, -0.02])
    np.testing.assert_allclose(moved.frame.p[:, 2], [0.01, -0.02], atol=1e-12)
    np.testing.assert_array_equal(moved.u, [0.0, 0.0])
    assert moved.points[0] != cs.points[0]
    with pytest.raises(ValueError, match="local coordinates are 0"):
        MeshContactSystem(obj, np.array([0.1]), np.array([0.0]), cs.points[:1])
    with pytest.raises(ModelError, match="no global"):
        obj.surface.frame(0.0, 0.0)


BOX = trimesh.creation.box((0.08, 0.06, 0.05))
FILLETED = MeshSurface.from_arrays(BOX.vertices, BOX.faces, fillet=0.004)


def test_a_fillet_rounds_a_crease_and_is_flat_beyond_it() -> None:
    """With a fillet the normal turns from one face's to the other's across the crease: at the
    edge it is the two faces' mean, at a corner the three faces', and beyond the fillet each
    face's own normal exactly."""
    s = FILLETED
    half = np.array([0.04, 0.03, 0.025])
    on_edge = s.closest([[0.04, 0.0, 0.025]])[0]  # the +x / +z edge, from the +x side
    mean = -np.array([1.0, 0.0, 1.0]) / math.sqrt(2)
    np.testing.assert_allclose(frame_at(s, on_edge).n, mean, atol=1e-12)
    corner = s.closest([half])[0]
    np.testing.assert_allclose(frame_at(s, corner).n, -np.ones(3) / math.sqrt(3), atol=1e-12)
    beyond = s.closest([[0.04, 0.0, 0.025 - 0.0041]])[0]
    np.testing.assert_array_equal(frame_at(s, beyond).n, [-1.0, 0.0, 0.0])
    # Halfway into the fillet: c = ½ (½)² = ⅛, ω = 1/7 — the normal leans by atan(1/7).
    half_in = s.closest([[0.04, 0.0, 0.025 - 0.002]])[0]
    n = frame_at(s, half_in).n
    assert math.degrees(math.atan2(-n[2], -n[0])) == pytest.approx(math.degrees(math.atan(1 / 7)))


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.9, 0.9), st.floats(0.0, 0.006), st.sampled_from([1.0, -1.0]))
def test_a_fillets_normal_is_continuous_across_the_edge_and_its_derivative_exact(
    along: float, depth: float, side: float
) -> None:
    """Either side of the +x / +z edge (and near its ends, where a third face's fillet joins),
    the normal from each face agrees at the edge, and ∂n matches central differences."""
    s = FILLETED
    y = 0.03 * along
    from_x = s.closest([[0.04, y, 0.025 - 1e-12]])[0]
    from_z = s.closest([[0.04 - 1e-12, y, 0.025]])[0]
    assert s.face_normals[from_x.face] @ s.face_normals[from_z.face] == pytest.approx(0.0)
    np.testing.assert_allclose(frame_at(s, from_x).n, frame_at(s, from_z).n, atol=1e-9)
    q = [0.04, y, 0.025 - depth] if side > 0 else [0.04 - depth, y, 0.025]
    at = s.closest([q])[0]
    b = np.asarray(at.bary)
    if min(b) < 1e-3:
        return  # on a face's own edge the one-sided difference would leave the face
    f = frame_at(s, at)
    h = 1e-8
    for p_d, n_d in ((f.p_u, f.n_u), (f.p_v, f.n_v)):
        rate = _rate(s, at.face, p_d)
        n_plus = frame_at(s, MeshPoint(at.face, tuple((b + h * rate).tolist()))).n
        n_minus = frame_at(s, MeshPoint(at.face, tuple((b - h * rate).tolist()))).n
        np.testing.assert_allclose((n_plus - n_minus) / (2 * h), n_d, rtol=1e-5, atol=1e-3)


def test_crossings_carry_a_contact_just_over_each_crease_it_can_walk_to() -> None:
    """From the +x face's centre of the 80 × 60 × 50 mm box, the eight straight walks
    (2 ρ = 50 mm long) cross onto the ±y and ±z faces, 0.1 ρ past the edge; an analytic
    surface's contacts have no crossings."""
    s = MeshSurface.from_arrays(BOX.vertices, BOX.faces)
    obj = mesh_object(s, 0.5)
    cs = mesh_contacts(obj, s.closest([[0.04, 0.0, 0.0], [-0.04, 0.0, 0.0]]))
    across = cs.crossings(0)
    ends = np.array([c.frame.p[0] for c in across])
    normals = np.array([c.frame.n[0] for c in across])
    assert len(across) == 8  # the diagonals reach the ±y faces, 34 mm off
    for c in across:
        np.testing.assert_array_equal(c.frame.p[1], cs.frame.p[1])  # the other stays
    depth = 0.1 * s.torque_scale
    on = {tuple(np.round(-n).astype(int)) for n in normals}
    assert on == {(0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)}
    for p, n in zip(ends, normals, strict=True):
        axis = int(np.argmax(np.abs(n)))
        assert abs(p[axis]) == pytest.approx([0.04, 0.03, 0.025][axis], abs=1e-12)
        assert 0.0 < 0.04 - p[0] <= depth + 1e-12  # past the edge by the depth of its path
    assert GraspObject.with_friction(Cylinder(R), 0.5).contacts([0.0], [0.0]).crossings(0) == []
    short = walk_across(s, cs.points[0], 0.0, 0.01, depth)  # 10 mm: short of the edge
    assert short is None
