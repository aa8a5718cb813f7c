from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from mansoc.domain import quality
from mansoc.domain.grasp import GraspObject
from mansoc.domain.objects import Cylinder, Sphere
from mansoc.domain.quality import ferrari_canny_epsilon, hull_facets
from tests.strategies import Surface, grasps

R = 0.0508


def test_sphere_equator_triple() -> None:
    obj = GraspObject.with_friction(Sphere(R), 0.5)
    eps = obj.contacts(np.radians([0, 120, 240]), np.zeros(3)).epsilon
    assert eps == pytest.approx(0.2579, abs=5e-5)


def test_rank_deficient_pair_has_zero_epsilon() -> None:
    obj = GraspObject.with_friction(Cylinder(R), 0.5)
    assert obj.contacts([0.0, np.pi], [0.0, 0.0]).epsilon == 0.0
    # The same pair's edges as columns (no two-contact shortcut): rank 5, so 0 as well.
    points = _edge_points(np.array([0.0, np.pi]), np.zeros(2), 0.5, sphere=False)
    assert np.linalg.matrix_rank(points, tol=1e-9) == 5
    assert ferrari_canny_epsilon(points.T) == 0.0
    # A third contact makes it a grasp: the zero was the pair's, not the function's.
    assert obj.contacts([0.0, np.pi, np.pi / 2], [0.0, 0.0, 0.01]).epsilon > 0.01


def test_origin_outside_hull_gives_zero() -> None:
    # All contacts on one side push the same way: the origin is not strictly inside.
    obj = GraspObject.with_friction(Sphere(R), 0.3)
    u, v = np.radians([0, 10, 20, 30]), np.radians([0, 20, -20, 5])
    assert obj.contacts(u, v).epsilon == 0.0
    points = _edge_points(u, v, 0.3, sphere=True)
    assert np.linalg.matrix_rank(points, tol=1e-9) == 6  # spanning: the hull decides, not rank
    facets = hull_facets(points)
    assert facets is not None
    assert float(facets[:, -1].max()) > 0  # the origin lies beyond some facet
    assert not _in_hull(points, np.zeros(6))  # and the LP agrees


def test_more_friction_is_never_worse() -> None:
    u, v = np.radians([0, 120, 240]), np.zeros(3)
    eps = [
        GraspObject.with_friction(Sphere(R), mu).contacts(u, v).epsilon for mu in (0.3, 0.5, 0.8)
    ]
    assert eps[0] < eps[1] < eps[2]


@given(st.floats(-np.pi, np.pi))
def test_invariant_under_rotation_about_the_axis(shift: float) -> None:
    obj = GraspObject.with_friction(Cylinder(R), 0.5)
    base = np.radians([0, 120, 240])
    v = np.array([0.01, -0.02, 0.0])
    e0 = obj.contacts(base, v).epsilon
    e1 = obj.contacts(base + shift, v).epsilon
    assert e0 > 0.01  # a grasp, so the invariance says something
    assert e1 == pytest.approx(e0, abs=1e-9)


def test_accepts_column_matrix_and_too_few_points() -> None:
    assert ferrari_canny_epsilon(np.eye(6)) == 0.0  # six points: no 6-D interior
    points = _edge_points(np.radians([0, 120, 240]), np.zeros(3), 0.5, sphere=True)
    assert ferrari_canny_epsilon(points.T) == pytest.approx(0.2579, abs=5e-5)  # (6, N) columns
    per_contact = np.moveaxis(points.reshape(3, 4, 6), -1, -2)  # (k, 6, m)
    assert ferrari_canny_epsilon(per_contact) == pytest.approx(0.2579, abs=5e-5)
    # The ball of the regular simplex's 7 vertices (±): a known radius.
    simplex = np.vstack([np.eye(6), np.full((1, 6), (1 - np.sqrt(7)) / 6)])
    simplex -= simplex.mean(axis=0)
    radius = float(np.linalg.norm(simplex[0])) / 6  # inradius = circumradius / d
    assert ferrari_canny_epsilon(simplex.T) == pytest.approx(radius, rel=1e-9)
    # As seven contacts of one edge wrench each (frictionless, say): the same ball.
    assert ferrari_canny_epsilon(simplex[:, :, None]) == pytest.approx(radius, rel=1e-9)


def _in_hull(points: np.ndarray, x: np.ndarray) -> bool:
    """Whether ``x`` is a convex combination of ``points`` (N, 6): an LP feasibility problem,
    independent of any hull."""
    n = points.shape[0]
    res = linprog(
        np.zeros(n),
        A_eq=np.vstack([points.T, np.ones((1, n))]),
        b_eq=np.concatenate([x, [1.0]]),
        bounds=[(0, None)] * n,
        method="highs",
    )
    return bool(res.status == 0)


def _least_weight(points: np.ndarray) -> float:
    """max t such that 0 = Σ λ_i p_i, Σ λ_i = 1, λ_i ≥ t (an LP over λ and t)."""
    n = points.shape[0]
    c = np.zeros(n + 1)
    c[-1] = -1.0
    a_eq = np.hstack([np.vstack([points.T, np.ones((1, n))]), np.zeros((7, 1))])
    b_eq = np.concatenate([np.zeros(6), [1.0]])
    a_ub = np.hstack([-np.eye(n), np.ones((n, 1))])  # t - λ_i <= 0
    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(n), A_eq=a_eq, b_eq=b_eq,
                  bounds=[(0, None)] * n + [(None, None)], method="highs")  # fmt: skip
    return float(-res.fun) if res.status == 0 else 0.0


@settings(max_examples=60, deadline=None)  # about one in eight random grasps has a ball
@given(grasps(min_size=3, max_size=8), st.integers(0, 2**31))
def test_epsilon_is_the_largest_ball_the_lp_finds_inside(
    grasp: tuple[Surface, np.ndarray, np.ndarray, float], seed: int
) -> None:
    """Any sphere or cylinder, 3-8 contacts anywhere on it: every point of the ball of radius
    0.999 ε lies in the hull (LP feasibility along random directions), and along the nearest
    facet's normal the point at 1.001 ε does not — the ball is inside and as large as it can
    be, checked by linear programs rather than by the hull."""
    surface, u, v, mu = grasp
    obj = GraspObject.with_friction(surface, mu)
    w = obj.contacts(u, v).wrenches[:, :, list(obj.contact_model.edge_columns)]
    points = np.ascontiguousarray(np.moveaxis(w, -2, -1).reshape(-1, 6))
    eps = ferrari_canny_epsilon(points.T)
    # Per contact (k, 6, m), as the grasp computes it, or as columns: the same epsilon.
    assert ferrari_canny_epsilon(w) == pytest.approx(eps, abs=1e-12)
    assert obj.contacts(u, v).epsilon == pytest.approx(eps, abs=1e-12)
    spanning = np.linalg.matrix_rank(points, tol=1e-9) == 6
    # With spanning edges the origin is inside the hull's interior exactly when it is a strictly
    # positive combination of them: the LP's largest least weight t tells.
    t = _least_weight(points) if spanning else 0.0
    if eps == 0.0:
        assert t < 1e-7  # no ball: the edges do not span, or no positive combination is zero
        return
    assert spanning
    assert t > 0
    rng = np.random.default_rng(seed)
    for d in rng.normal(size=(12, 6)):
        assert _in_hull(points, 0.999 * eps * d / np.linalg.norm(d))
    facets = hull_facets(points)
    assert facets is not None
    nearest = facets[int(np.argmax(facets[:, -1]))]
    assert -float(nearest[-1]) == pytest.approx(eps, rel=1e-12)
    assert not _in_hull(points, 1.001 * eps * nearest[:-1])


def _edge_points(u: np.ndarray, v: np.ndarray, mu: float, sphere: bool) -> np.ndarray:
    """Every contact's friction-pyramid edge wrenches as rows ``(4k, 6)``."""
    obj = GraspObject.with_friction(Sphere(R) if sphere else Cylinder(R), mu)
    cs = obj.contacts(u, v)
    w = cs.wrenches[:, :, list(obj.contact_model.edge_columns)]
    return np.ascontiguousarray(np.moveaxis(w, -2, -1).reshape(-1, 6))


@given(
    st.integers(3, 8).flatmap(
        lambda n: st.tuples(
            st.lists(st.floats(-np.pi, np.pi), min_size=n, max_size=n),
            st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n),
        )
    ),
    st.sampled_from([0.3, 0.5, 0.8]),
    st.booleans(),
)
def test_the_unmerged_hull_gives_qhulls_default_epsilon(
    uv: tuple[list[float], list[float]], mu: float, sphere: bool
) -> None:
    u, v = np.array(uv[0]), np.array(uv[1]) * (0.8 if sphere else 0.02)
    points = _edge_points(u, v, mu, sphere)
    fast, merged = hull_facets(points), hull_facets(points, merge=True)
    if merged is None:
        # Qhull's defaults gave up (a precision error in 6-D); an unmerged hull is only kept
        # when it proves itself: every point inside every facet.
        if fast is not None:
            assert float((points @ fast[:, :-1].T + fast[:, -1]).max()) <= 1e-10
        return
    assert fast is not None
    # The two builds' facet planes agree to Qhull's round-off (~1e-12 here).
    assert float((-fast[:, -1]).min()) == pytest.approx(float((-merged[:, -1]).min()), abs=1e-10)


def test_a_hull_that_leaves_a_point_outside_is_not_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    points = _edge_points(np.radians([0, 120, 240]), np.zeros(3), 0.5, True)
    real = ConvexHull

    class Bad:
        def __init__(self, pts: np.ndarray) -> None:
            hull = real(pts)
            self.neighbors = hull.neighbors
            self.equations = hull.equations.copy()
            self.equations[0, -1] += 0.5  # pulls a facet inwards, past its own vertices

    def spy(pts: np.ndarray, qhull_options: str | None = None) -> object:
        return Bad(pts) if qhull_options == "Q0" else real(pts)

    monkeypatch.setattr(quality, "ConvexHull", spy)
    facets = hull_facets(points)
    assert facets is not None
    np.testing.assert_array_equal(facets, real(points).equations)
    assert ferrari_canny_epsilon(points.T) == pytest.approx(0.2579, abs=5e-5)


@given(
    st.lists(st.floats(-np.pi, np.pi), min_size=2, max_size=2),
    st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2),
    st.booleans(),
)
def test_two_contacts_never_span_the_wrench_space(
    u: list[float], v: list[float], sphere: bool
) -> None:
    """The shortcut's reason: no pair of point contacts resists a moment about its own line."""
    points = _edge_points(np.array(u), np.array(v) * (0.8 if sphere else 0.02), 0.8, sphere)
    assert np.linalg.matrix_rank(points, tol=1e-9) <= 5
    obj = GraspObject.with_friction(Sphere(R) if sphere else Cylinder(R), 0.8)
    assert obj.contacts(np.array(u), np.array(v) * (0.8 if sphere else 0.02)).epsilon == 0.0


def test_a_hull_that_holds_is_kept_from_one_qhull_call(monkeypatch: pytest.MonkeyPatch) -> None:
    """The unmerged hull of a well-posed grasp proves itself (closed, no point outside): Qhull
    is not asked again with its defaults."""
    points = _edge_points(np.radians([0, 120, 240]), np.zeros(3), 0.5, True)
    calls: list[str | None] = []
    real = ConvexHull

    def spy(pts: np.ndarray, qhull_options: str | None = None) -> object:
        calls.append(qhull_options)
        return real(pts, qhull_options=qhull_options)

    monkeypatch.setattr(quality, "ConvexHull", spy)
    facets = hull_facets(points)
    assert calls == ["Q0"]
    assert facets is not None
    assert float((points @ facets[:, :-1].T + facets[:, -1]).max()) <= 1e-10


def test_no_hull_is_no_ball(monkeypatch: pytest.MonkeyPatch) -> None:
    """Where Qhull builds no hull at all, epsilon is 0 (not a stale or made-up radius)."""
    points = _edge_points(np.radians([0, 120, 240]), np.zeros(3), 0.5, True)
    monkeypatch.setattr(quality, "hull_facets", lambda _points: None)
    assert ferrari_canny_epsilon(points.T) == 0.0


def _box(low: float) -> np.ndarray:
    """The 64 corners of the box [low, 2] × [-1, 1]^5: its nearest facet is x1 = low."""
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=6)))
    lo = np.array([low, -1, -1, -1, -1, -1.0])
    hi = np.array([2.0, 1, 1, 1, 1, 1])
    return lo + corners * (hi - lo)


def test_a_ball_no_larger_than_the_interior_tolerance_is_no_ball() -> None:
    # Axis-aligned facets through exact coordinates: Qhull's offsets are exact here.
    assert ferrari_canny_epsilon(_box(-2e-12).T) == 2e-12
    assert ferrari_canny_epsilon(_box(-1e-12).T) == 0.0  # exactly the tolerance: not inside
    assert ferrari_canny_epsilon(_box(0.0).T) == 0.0
    assert ferrari_canny_epsilon(_box(-0.25).T) == 0.25


def test_points_that_span_six_dimensions_only_below_the_rank_tolerance_give_zero() -> None:
    # A 5-D cross-polytope, and two points 1e-10 off its hyperplane: Qhull builds a hull
    # 1e-10 thick, but at the rank tolerance (1e-9) the points do not span the wrench space.
    flat = np.hstack([np.vstack([np.eye(5), -np.eye(5)]), np.zeros((10, 1))])
    points = np.vstack([flat, [[0, 0, 0, 0, 0, 1e-10], [0, 0, 0, 0, 0, -1e-10]]])
    facets = hull_facets(points)
    assert facets is not None
    assert float((-facets[:, -1]).min()) > 5e-11  # a hull, thin
    assert ferrari_canny_epsilon(points.T) == 0.0
    thick = points.copy()
    thick[-2:, -1] *= 1e8  # 0.01 off: spanning, and a ball
    assert ferrari_canny_epsilon(thick.T) > 1e-3


def test_six_points_never_have_an_interior() -> None:
    # Six points in general position in 6-D span it, but their hull is a 5-D simplex at most.
    points = np.random.default_rng(6).normal(size=(6, 6))
    assert np.linalg.matrix_rank(points, tol=1e-9) == 6
    assert ferrari_canny_epsilon(points.T) == 0.0


@pytest.mark.parametrize(
    ("scale", "outside", "holds"),
    [
        (0.5, 0.75e-10, True),  # below 1 the tolerance stays absolute: 1e-10
        (1.0, 1e-10, True),  # exactly the tolerance: kept
        (1.0, 1.5e-10, False),
        (4.0, 3e-10, True),  # relative to the largest coordinate: 4e-10
        (4.0, 5e-10, False),
    ],
)
def test_an_unmerged_hull_holds_within_round_off_of_its_points(
    scale: float, outside: float, holds: bool
) -> None:
    # Two facets of a made-up hull, x1 <= -outside and -x1 <= scale: the origin lies beyond
    # the first by exactly `outside`, every other point inside.
    points = np.array([[-scale, 0.0], [0.0, 0.0], [0.0, -scale]])
    equations = np.array([[1.0, 0.0, outside], [-1.0, 0.0, -scale]])
    closed = np.zeros((2, 1), dtype=np.intc)
    assert quality._holds(points, equations, closed) is holds
    assert quality._holds(points, equations, closed - 1) is False  # a facet without neighbour
