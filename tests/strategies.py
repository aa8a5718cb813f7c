"""Hypothesis strategies shared by the fuzzing tests."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import strategies as st

from mansoc.domain.objects import Cylinder, Sphere

__all__ = ["contact_sites", "grasps", "json_values", "surfaces"]

Surface = Cylinder | Sphere


def json_values(max_leaves: int = 20, max_size: int = 5) -> st.SearchStrategy[Any]:
    """Any JSON-like value (as YAML or a JSON parser would hand it over), NaN and ±inf included."""
    leaf = (
        st.none()
        | st.booleans()
        | st.integers(-(10**12), 10**12)
        | st.floats(allow_nan=True, allow_infinity=True)
        | st.text(max_size=20)
    )
    return st.recursive(
        leaf,
        lambda inner: (
            st.lists(inner, max_size=max_size)
            | st.dictionaries(st.text(max_size=8), inner, max_size=max_size)
        ),
        max_leaves=max_leaves,
    )


def surfaces() -> st.SearchStrategy[Surface]:
    """Spheres and cylinders — infinite or finite — of random size (2 to 10 cm radius)."""
    radius = st.floats(0.02, 0.1)
    length = st.none() | st.floats(0.02, 0.3)
    cylinders = st.builds(Cylinder, radius, length)
    return cylinders | st.builds(Sphere, radius)


def _v(surface: Surface) -> st.SearchStrategy[float]:
    if isinstance(surface, Sphere):
        return st.floats(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3)  # short of the poles
    half = 0.15 if surface.length is None else surface.length / 2
    return st.floats(-half, half)


def contact_sites(
    surface: Surface, min_size: int = 2, max_size: int = 8
) -> st.SearchStrategy[tuple[np.ndarray, np.ndarray]]:
    """``(u, v)`` of ``min_size`` to ``max_size`` contacts anywhere on ``surface``."""
    site = st.tuples(st.floats(-math.pi, math.pi), _v(surface))
    return st.lists(site, min_size=min_size, max_size=max_size).map(
        lambda sites: (np.array([a for a, _ in sites]), np.array([b for _, b in sites]))
    )


def grasps(
    min_size: int = 2, max_size: int = 8
) -> st.SearchStrategy[tuple[Surface, np.ndarray, np.ndarray, float]]:
    """A random surface, contacts anywhere on it and a friction coefficient (0, or 0.05 to 1:
    a μ of 1e-9 puts the friction columns at the rank tolerance, a question of round-off)."""
    return surfaces().flatmap(
        lambda surface: st.tuples(
            st.just(surface),
            contact_sites(surface, min_size, max_size),
            st.just(0.0) | st.floats(0.05, 1.0),  # frictionless, or friction the rank can see
        ).map(lambda t: (t[0], t[1][0], t[1][1], t[2]))
    )
