"""Shared fixtures: an isolated workspace cache and the shipped models."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

# Derandomized: CI sees the same examples on every run (a new failure comes with a new change,
# not with the day's luck). HYPOTHESIS_PROFILE=explore searches afresh, with more examples;
# mutation testing (benchmarks/mutation.py) runs a module's tests once per mutant: fewer.
for _name, _examples, _fixed in (
    ("mansoc", 60, True),
    ("explore", 500, False),
    ("mutation", 20, True),
):
    settings.register_profile(
        _name,
        max_examples=_examples,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow],
        derandomize=_fixed,
    )
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "mansoc"))

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session", autouse=True)
def cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Every test session builds into its own cache, never the user's."""
    path = tmp_path_factory.mktemp("cache")
    old = os.environ.get("MANSOC_CACHE_DIR")
    os.environ["MANSOC_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        os.environ.pop("MANSOC_CACHE_DIR", None)
    else:
        os.environ["MANSOC_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def utah_mit():  # type: ignore[no-untyped-def]
    from mansoc.config import load_hand_model

    return load_hand_model(CONFIGS / "hands" / "utah_mit.yaml")


@pytest.fixture(scope="session")
def finger(utah_mit):  # type: ignore[no-untyped-def]
    return utah_mit.finger("index").model


@pytest.fixture(scope="session")
def workspace(finger, cache_dir):  # type: ignore[no-untyped-def]
    from mansoc.domain.workspace_cache import load_or_build

    model, _ = load_or_build(finger, progress=False)
    return model


# Small steps, and the fixed-step steepest descent: fig10's conditioning takes ~3000
# iterations, 2–3 s here (15 s before the compiled kernels), where the shipped settings take
# 16 and milliseconds.
SLOW_CONDITIONING = {
    "object_descent": "steepest",
    "object_step": 0.00005,
    "hand_step": 0.00002,
    "min_hand_step": 1e-8,
    "max_iterations": 100000,
}


def slow_fig10(tmp_path: Path, hardware: str) -> Path:
    """fig10 with small steps, then holding the grasp: a run that takes long enough to be
    interrupted mid-way, however fast the planner has become."""
    import yaml

    cfg = yaml.safe_load((CONFIGS / "fig10_four_fingers.yaml").read_text())
    cfg["conditioning"].update(SLOW_CONDITIONING)  # 2–3 s here ...
    # ... then ~100 000 control steps, a minute or more: the killing tests end it long before.
    cfg["actuation"] = {
        "motion": "hold",
        "steps": 100000,
        "mass": 0.5,
        "gravity": [0.0, 0.0, -9.81],
        "min_grip": 1.0,
        # fig10's grasp does not meet the task exactly (error ~0.01): an envelope that asks
        # 1e-6 would end the hold at its first step.
        "envelope": {"max_error": 0.05},
    }
    cfg["hardware"] = hardware
    path = tmp_path / "long.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The slow tests first (a stable sort: otherwise in file order), so that with the
    suite's two workers (``make test``: pytest-xdist, one file per worker at a time) the
    longest files start at once and the short ones fill in behind them. Not where the caller
    gave the order (``MANSOC_TEST_ORDER=given``: ``make mutation`` runs a mutant's tests
    fastest first, to stop at the first that fails)."""
    if os.environ.get("MANSOC_TEST_ORDER") == "given":
        return
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
