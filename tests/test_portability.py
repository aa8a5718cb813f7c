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
import queue as queue_module
import signal
import subprocess
import sys
import threading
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
    """Condition every shipped config in fresh processes: :data:`PROBES` of them sharing one
    workspace cache, each handed the next config as it finishes one (the mesh experiments,
    the longest on the numpy path, first); the BLAS they ran and the rows."""
    full = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "MANSOC_KERNELS")}
    full.update(env)
    full["MANSOC_CACHE_DIR"] = str(tmp / "cache")  # the workspace model built under it, too
    paths = sorted(CONFIGS.glob("*.yaml"), key=lambda p: (not p.stem.startswith("mesh_"), p.stem))
    queue = [str(p) for p in paths]
    procs: list[subprocess.Popen[str]] = []
    errors = []
    for k in range(PROBES):
        err = (tmp / f"probe-{k}.err").open("w")
        errors.append(err)
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "tests.portability_probe", "-"],
                cwd=ROOT,
                env=full,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=err,
                text=True,
                bufsize=1,
            )
        )
    blas: dict[str, Any] = {}
    rows: dict[str, dict[str, Any]] = {}
    lines: queue_module.Queue[tuple[int, str]] = queue_module.Queue()

    def read(k: int, p: subprocess.Popen[str]) -> None:  # a probe's lines, as they come
        assert p.stdout is not None
        for line in p.stdout:
            lines.put((k, line))
        lines.put((k, ""))

    readers = [threading.Thread(target=read, args=(k, p), daemon=True) for k, p in enumerate(procs)]
    try:
        for p, reader in zip(procs, readers, strict=True):
            reader.start()
            _hand_out(p, queue)
        running = len(procs)
        while running:
            k, line = lines.get(timeout=900)
            if not line:  # the probe ended
                running -= 1
                continue
            row = json.loads(line)
            if "config" not in row:  # the first line: the BLAS libraries (in any order)
                libs = {**row, "blas": sorted(row["blas"], key=json.dumps)}
                blas = blas or libs
                assert libs == blas  # every probe of a variant ran the same BLAS and path
                continue
            rows[row["config"]] = row
            _hand_out(procs[k], queue)
        for p in procs:
            p.wait(timeout=60)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        for err in errors:
            err.close()
    if any(p.returncode == -signal.SIGILL for p in procs):
        pytest.skip(f"this CPU cannot run {env} (SIGILL)")
    for k, p in enumerate(procs):
        assert p.returncode == 0, (tmp / f"probe-{k}.err").read_text()[-3000:]
    return blas, rows


def _hand_out(p: subprocess.Popen[str], queue: list[str]) -> None:
    """The next config to the probe ``p``; none left: its stdin closed, so that it ends."""
    assert p.stdin is not None
    if queue:
        p.stdin.write(queue.pop(0) + "\n")
        p.stdin.flush()
    else:
        p.stdin.close()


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
