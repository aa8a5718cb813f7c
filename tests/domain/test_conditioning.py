"""The Object Prerogative's gradient: analytic, checked against central differences."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mansoc.domain.conditioning import error_gradient, error_gradient_fd
from mansoc.domain.grasp import GraspObject
from mansoc.domain.objects import Cylinder, Sphere
from mansoc.domain.task import Task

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
    task = Task(np.array(robustness), np.array(load))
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
    # Away from the kinks of max and min (a central difference may straddle one: rare).
    scale = max(1.0, float(np.abs(numeric).max()))
    close = np.abs(analytic - numeric) <= 1e-5 * scale
    assert close.mean() >= 0.9, (analytic, numeric)


def test_known_gradient_two_antipodal_contacts() -> None:
    """Two antipodal contacts on the cylinder's equator, robustness in torque about z: turning
    both the same way about the axis changes nothing, so the two u-components are equal and
    opposite-signed moves cancel; the analytic and numeric values agree to 1e-7."""
    obj = GraspObject.with_friction(Cylinder(0.0508), 0.5)
    cs = obj.contacts(np.radians([10.0, 190.0]), np.array([0.0, 0.0]))
    task = Task(np.array([1.0, 1.0, 0, 0, 0, 0.5]), np.zeros(6))
    g = error_gradient(cs, task, [True, True])
    np.testing.assert_allclose(g, error_gradient_fd(cs, task, [True, True]), atol=1e-7)
    np.testing.assert_allclose(g[0, 0], g[1, 0], atol=1e-9)  # symmetric about the axis
