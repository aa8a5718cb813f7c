from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mansoc.domain.objects import Cylinder, Sphere, SurfaceFrame
from mansoc.errors import ModelError

R = 0.0508
us = st.floats(-np.pi, np.pi, allow_nan=False)
heights = st.floats(-0.2, 0.2, allow_nan=False)
lats = st.floats(-1.5, 1.5, allow_nan=False)

FIELDS = ("p", "n", "t1", "t2")


def _check_frame(f: SurfaceFrame) -> None:
    for v in (f.n, f.t1, f.t2):
        np.testing.assert_allclose(np.linalg.norm(v), 1.0, atol=1e-12)
    assert abs(np.dot(f.n, f.t1)) < 1e-12
    assert abs(np.dot(f.n, f.t2)) < 1e-12
    assert abs(np.dot(f.t1, f.t2)) < 1e-12


def _check_derivatives(surface: Cylinder | Sphere, u: float, v: float) -> None:
    h = 1e-6
    f = surface.frame(u, v)
    fu_p, fu_m = surface.frame(u + h, v), surface.frame(u - h, v)
    fv_p, fv_m = surface.frame(u, v + h), surface.frame(u, v - h)
    for name in FIELDS:
        du = (getattr(fu_p, name) - getattr(fu_m, name)) / (2 * h)
        dv = (getattr(fv_p, name) - getattr(fv_m, name)) / (2 * h)
        np.testing.assert_allclose(getattr(f, f"{name}_u"), du, atol=1e-7)
        np.testing.assert_allclose(getattr(f, f"{name}_v"), dv, atol=1e-7)


@given(us, heights)
def test_cylinder_frame_orthonormal_inward_and_on_surface(u: float, v: float) -> None:
    cyl = Cylinder(R)
    f = cyl.frame(u, v)
    _check_frame(f)
    # Inward: moving along n from the surface point goes toward the axis.
    assert np.hypot(*(f.p + 1e-3 * f.n)[:2]) < R
    assert abs(float(cyl.signed_distance(f.p))) < 1e-12


@given(us, lats)
def test_sphere_frame_orthonormal_inward_and_on_surface(u: float, v: float) -> None:
    sph = Sphere(R)
    f = sph.frame(u, v)
    _check_frame(f)
    np.testing.assert_allclose(f.n, -f.p / R, atol=1e-12)
    assert abs(float(sph.signed_distance(f.p))) < 1e-12


@given(us, heights)
def test_cylinder_derivatives_match_finite_differences(u: float, v: float) -> None:
    _check_derivatives(Cylinder(R), u, v)


@given(us, lats)
def test_sphere_derivatives_match_finite_differences(u: float, v: float) -> None:
    _check_derivatives(Sphere(R), u, v)


def test_cylinder_matches_design_convention() -> None:
    f = Cylinder(R).frame(np.pi / 2, 0.1)
    np.testing.assert_allclose(f.p, [0, R, 0.1], atol=1e-15)
    np.testing.assert_allclose(f.n, [0, -1, 0], atol=1e-15)
    np.testing.assert_allclose(f.t1, [-1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(f.t2, [0, 0, 1])


def test_sphere_tangent_defined_at_poles() -> None:
    f = Sphere(R).frame(0.3, np.pi / 2)
    _check_frame(f)
    assert np.all(np.isfinite(f.t1))


def test_vectorised_frames_have_leading_shape() -> None:
    f = Cylinder(R).frame(np.zeros(4), np.linspace(0, 1, 4))
    assert f.p.shape == (4, 3)
    assert f.t2_u.shape == (4, 3)


def test_finite_cylinder_bounds_and_distance() -> None:
    cyl = Cylinder(R, length=0.2)
    u, v = cyl.clamp(4.0, 0.5)
    assert v == pytest.approx(0.1)
    assert -np.pi <= float(u) < np.pi
    assert float(cyl.signed_distance([0, 0, 0.15])) == pytest.approx(0.05)
    assert float(cyl.signed_distance([0, 0, 0])) == pytest.approx(-R)
    inflated = cyl.inflated(0.01)
    assert inflated.radius == pytest.approx(R + 0.01)
    assert inflated.length == pytest.approx(0.22)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_rejects_bad_radius(bad: float) -> None:
    with pytest.raises(ModelError):
        Cylinder(bad)
    with pytest.raises(ModelError):
        Sphere(bad)


@given(st.floats(-3.1, 3.1), st.floats(-0.1, 0.1), st.floats(-0.02, 0.05))
def test_cylinder_closest_point_is_the_site_under_a_point(u: float, v: float, out: float) -> None:
    """A point ``out`` metres along the outward normal of a site projects back onto it."""
    c = Cylinder(0.05, 0.3)
    f = c.frame(u, v)
    uu, vv = c.closest(f.p - out * f.n)
    np.testing.assert_allclose([math.remainder(float(uu) - u, 2 * math.pi), vv - v], 0, atol=1e-9)


@given(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-0.02, 0.05))
def test_sphere_closest_point_is_the_site_under_a_point(u: float, v: float, out: float) -> None:
    s = Sphere(0.05)
    f = s.frame(u, v)
    uu, vv = s.closest(f.p - out * f.n)
    np.testing.assert_allclose([math.remainder(float(uu) - u, 2 * math.pi), vv - v], 0, atol=1e-9)
