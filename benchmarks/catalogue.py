"""The catalogue sweep's throughput (docs/catalogue.md): fig10 at level 1 × 4 rolls (168 rows)
on a process pool of one and of two workers (conditionings per second, and the scaling), and
the same sweep as Ray tasks on a local Ray cluster of two CPUs against the two-worker pool
(target: at most 1.3× the pool's wall time). Each sweep writes into a fresh directory; the
pool's figures include starting its workers, Ray's connecting to the running cluster."""

from __future__ import annotations

import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import Figure
from mansoc.experiment.cluster import local_token

RUNS = 3


def _wall(root: Path, workers: int, ray_address: str | None = None) -> float:
    from mansoc.experiment.catalogue import Sweep, sweep

    spec = Sweep(root / "configs" / "fig10_four_fingers.yaml", 1, 4)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        sweep(spec, Path(tmp) / "cat", workers=workers, ray_address=ray_address)
        return time.perf_counter() - t0


def catalogue_throughput(root: Path) -> list[Figure]:
    rows = 168
    one, two, on_ray = [], [], []
    ray = str(Path(sys.executable).parent / "ray")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    home = tempfile.mkdtemp(prefix="mansoc-ray-")
    token = local_token(Path(home))
    saved = os.environ.get("RAY_AUTH_TOKEN_PATH")
    if token is not None:  # the head and this process's client read it
        os.environ["RAY_AUTH_TOKEN_PATH"] = str(token)
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    subprocess.run(
        [ray, "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false",
         "--disable-usage-stats"],
        capture_output=True, env=env, timeout=120, check=True,
    )  # fmt: skip
    try:
        for _ in range(RUNS):  # interleaved: the host's drift hits all three alike
            one.append(_wall(root, workers=1))
            two.append(_wall(root, workers=2))
            on_ray.append(_wall(root, workers=2, ray_address=f"127.0.0.1:{port}"))
    finally:
        subprocess.run([ray, "stop", "--force"], capture_output=True, env=env, timeout=60)
        if saved is None:
            os.environ.pop("RAY_AUTH_TOKEN_PATH", None)
        else:
            os.environ["RAY_AUTH_TOKEN_PATH"] = saved
        shutil.rmtree(home, ignore_errors=True)
    m1, m2, mr = (statistics.median(x) for x in (one, two, on_ray))
    return [
        Figure("catalogue", "fig10 level 1 × 4 rolls, 1 worker", f"{rows / m1:.1f} rows/s"),
        Figure(
            "catalogue",
            "the same, 2 workers",
            f"{rows / m2:.1f} rows/s",
            "1 worker",
            f"{m1 / m2:.2f}× faster",
        ),
        Figure(
            "catalogue",
            "the same as Ray tasks (local cluster, 2 CPUs)",
            f"{mr:.1f} s",
            f"2-worker pool {m2:.1f} s",
            f"{mr / m2:.2f}×",
            "≤ 1.3×",
            mr / m2 <= 1.3,
        ),
    ]
