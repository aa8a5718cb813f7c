"""Hypothesis strategies shared by the fuzzing tests."""

from __future__ import annotations

from typing import Any

from hypothesis import strategies as st

__all__ = ["json_values"]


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
