"""Integration tests here spawn real processes: none outlives its test."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.io.processes import kill_spawned


@pytest.fixture(autouse=True)
def no_process_left_behind() -> Iterator[None]:
    """Whatever a test spawned is gone after it, even when the test failed half-way."""
    yield
    kill_spawned()
