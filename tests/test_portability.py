"""One answer on every machine: every shipped experiment conditions alike under each OpenBLAS
core type and on the numpy kernel path, each in its own process with its own workspace cache.

The numpy variant is also the test that the compiled kernels restate the numpy definitions:
same status, iterations, sites, errors and hand scores, end to end on every shipped config.

The reference is a process with the machine's defaults. A core type the CPU cannot run dies of
SIGILL; that variant is skipped, and says so.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.conftest import CONFIGS, ROOT

pytestmark = pytest.mark.slow

VARIANTS = {
    "Prescott": {"OPENBLAS_CORETYPE": "Prescott"},
    "Sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
    "Haswell": {"OPENBLAS_CORETYPE": "Haswell"},
    "Zen": {"OPENBLAS_CORETYPE": "Zen"},
    "numpy": {"MANSOC_KERNELS": "numpy"},
}
SITE_TOL = 1e-6  # rad and m
ERROR_REL = 1e-9
ERROR_ABS = 1e-12  # "both under tolerance": errors this small are zero to the planner


PROBES = 2  # processes per variant, side by side: the machine's two cores


def probe(tmp: Path, env: dict[str, str]) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """Condition every shipped config in fresh processes (:data:`PROBES` of them, each a share
    of the configs, sharing one workspace cache); the BLAS they ran and the rows."""
    full = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "MANSOC_KERNELS")}
    full.update(env)
    full["MANSOC_CACHE_DIR"] = str(tmp / "cache")  # the workspace model built under it, too
    configs = [str(p) for p in sorted(CONFIGS.glob("*.yaml"))]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "tests.portability_probe", *configs[k::PROBES]],
            cwd=ROOT,
            env=full,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for k in range(PROBES)
    ]
    outputs = [p.communicate(timeout=900) for p in procs]
    if any(p.returncode == -signal.SIGILL for p in procs):
        pytest.skip(f"this CPU cannot run {env} (SIGILL)")
    blas: dict[str, Any] = {}
    rows: dict[str, dict[str, Any]] = {}
    for p, (stdout, stderr) in zip(procs, outputs, strict=True):
        assert p.returncode == 0, stderr[-3000:]
        lines = [json.loads(line) for line in stdout.splitlines()]
        # Every process of a variant ran the same BLAS libraries (in any order) and path.
        libs = {**lines[0], "blas": sorted(lines[0]["blas"], key=json.dumps)}
        blas = blas or libs
        assert libs == blas
        rows.update({row["config"]: row for row in lines[1:]})
    return blas, rows


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    return probe(tmp_path_factory.mktemp("reference"), {})[1]


def _close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return math.isclose(a, b, rel_tol=ERROR_REL, abs_tol=ERROR_ABS)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_every_config_conditions_alike(
    variant: str, reference: dict[str, dict[str, Any]], tmp_path: Path
) -> None:
    blas, rows = probe(tmp_path, VARIANTS[variant])
    if variant == "numpy":
        assert blas["kernels"] is False
    else:
        assert blas["blas"], "no OpenBLAS found to switch"
    assert set(rows) == set(reference) == {p.stem for p in CONFIGS.glob("*.yaml")}
    for name, ref in reference.items():
        got = rows[name]
        assert (got["status"], got["iterations"]) == (ref["status"], ref["iterations"]), name
        np.testing.assert_allclose(got["u"], ref["u"], rtol=0, atol=SITE_TOL, err_msg=name)
        np.testing.assert_allclose(got["v"], ref["v"], rtol=0, atol=SITE_TOL, err_msg=name)
        np.testing.assert_allclose(
            got["positions"], ref["positions"], rtol=0, atol=SITE_TOL, err_msg=name
        )
        assert _close(got["error"], ref["error"]), (name, got["error"], ref["error"])
        assert _close(got["hand_score"], ref["hand_score"]), name
        if ref["hand_position"] is None:
            assert got["hand_position"] is None, name
            continue
        np.testing.assert_allclose(
            got["hand_position"], ref["hand_position"], rtol=0, atol=SITE_TOL, err_msg=name
        )
        np.testing.assert_allclose(
            got["hand_rotation"], ref["hand_rotation"], rtol=0, atol=SITE_TOL, err_msg=name
        )
