"""`make bench`: every benchmark of issue 6 side by side with its baseline, medians and spreads.

Writes the table to the terminal and to ``benchmarks/RESULTS.md`` (machine, date, each figure).
Workspace model (docs/conventions.md, Workspace model): a cold build of one finger's model at
the default 6.35 mm bin (target < 10 s) against a cached load (target < 100 ms), each in a fresh
temporary cache directory. The other groups are documented in their modules:
``conditioning``, ``runtime``, ``io_bench``, ``security``, ``simulation``.
"""

from __future__ import annotations

import datetime
import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from rich.console import Console
from rich.table import Table

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.catalogue import catalogue_throughput  # noqa: E402
from benchmarks.common import Figure, ms, timed  # noqa: E402
from benchmarks.conditioning import conditioning_speed, object_scaling  # noqa: E402
from benchmarks.io_bench import bus_round_trip, recorder_cost, state_stream  # noqa: E402
from benchmarks.meshes import (  # noqa: E402
    big_bottle,
    distance_grid_cache,
    mesh_hand,
    mesh_migration,
)
from benchmarks.runtime import (  # noqa: E402
    actuation_cycle,
    actuation_in_society,
    actuation_on_mujoco,
    society_overhead,
)
from benchmarks.security import bus_under_load, secure_round_trip  # noqa: E402
from benchmarks.simulation import realtime_factor  # noqa: E402
from mansoc.config import load_hand_model  # noqa: E402
from mansoc.domain.workspace_cache import load_or_build  # noqa: E402

SETTLE_S = 2.0


def workspace() -> list[Figure]:
    finger = load_hand_model(ROOT / "configs" / "hands" / "utah_mit.yaml").finger("index").model
    cold: list[float] = []
    warm: list[float] = []
    for _ in range(3):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            load_or_build(finger, cache_dir=Path(tmp), progress=False)
            cold.append(time.perf_counter() - t0)
            warm.extend(
                timed(lambda d=Path(tmp): load_or_build(finger, cache_dir=d, progress=False), 10)
            )
    return [
        Figure(
            "workspace",
            "cold build (1 finger, 6.35 mm bins)",
            ms(cold),
            target="< 10 s",
            met=statistics.median(cold) < 10,
        ),
        Figure(
            "workspace",
            "cached load",
            ms(warm),
            "cold build",
            f"{statistics.median(warm) / statistics.median(cold):.4f}",
            "< 100 ms",
            statistics.median(warm) < 0.1,
        ),
    ]


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{platform.system()} {platform.release()}, {cpu}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}"
    )


def blas() -> str:
    """The BLAS libraries loaded and the core type each runs (threadpoolctl), and the kernel
    path: what a run's numbers depend on besides the CPU."""
    from threadpoolctl import threadpool_info

    from mansoc.domain import kernels

    libs = [
        f"{lib.get('internal_api')} {lib.get('version')} ({lib.get('architecture', '?')})"
        for lib in threadpool_info()
        if lib.get("user_api") == "blas"
    ]
    forced = os.environ.get("OPENBLAS_CORETYPE")
    return (
        f"{', '.join(libs) or 'none found'}"
        f"{f'; OPENBLAS_CORETYPE={forced}' if forced else ''}; kernels: {kernels.backend()}"
    )


def write_results(figures: list[Figure], path: Path, started: datetime.datetime) -> None:
    lines = [
        "# Benchmark results",
        "",
        f"- date: {started:%Y-%m-%d %H:%M} UTC",
        f"- machine: {machine()}",
        f"- BLAS (core type in use): {blas()}",
        "- `make bench` (benchmarks/run.py); medians, spread = interquartile range; every ratio "
        "is against a baseline measured in the same run.",
        "",
        "| group | measure | median | baseline | ratio | target | verdict |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {f.group} | {f.measure} | {f.value} | {f.baseline} | {f.ratio} | {f.target} | "
        f"{f.verdict} |"
        for f in figures
    ]
    path.write_text("\n".join(lines) + "\n")


def _in_tmp(bench: Callable[[Path, Path], list[Figure]]) -> list[Figure]:
    """``bench(ROOT, tmp)`` with a temporary directory of its own."""
    with tempfile.TemporaryDirectory() as tmp:
        return bench(ROOT, Path(tmp))


def main() -> None:
    started = datetime.datetime.now(datetime.UTC)
    t0 = time.perf_counter()
    figures: list[Figure] = []
    console = Console()
    # The workspace group goes last and every group starts after a pause: on this VM a few
    # seconds of full load (the cold builds) slow whatever follows by up to 2x for a while.
    for name, bench in (
        ("conditioning", lambda: conditioning_speed(ROOT)),
        ("scaling", object_scaling),
        ("runtime", society_overhead),
        ("actuation", lambda: actuation_cycle(ROOT)),
        ("actuation loop", lambda: actuation_in_society(ROOT)),
        ("actuation on MuJoCo", lambda: actuation_on_mujoco(ROOT)),
        ("simulation", lambda: realtime_factor(ROOT)),
        ("bus", bus_round_trip),
        ("state stream", state_stream),
        ("secure bus", secure_round_trip),
        ("bus under load", lambda: bus_under_load(ROOT)),
        ("logging", lambda: recorder_cost(ROOT)),
        ("meshes", lambda: mesh_migration(ROOT)),
        ("meshes: a hand", lambda: mesh_hand(ROOT)),
        ("meshes: 20,000 faces", lambda: _in_tmp(big_bottle)),
        ("meshes: the distance grid", lambda: _in_tmp(distance_grid_cache)),
        ("catalogue", lambda: catalogue_throughput(ROOT)),
        ("workspace", workspace),
    ):
        with console.status(f"benchmark: {name}"):
            time.sleep(SETTLE_S)
            figures += bench()
    table = Table(title="mansoc benchmarks (medians)")
    for col in ("group", "measure", "median", "baseline", "ratio", "target", "verdict"):
        table.add_column(col)
    for f in figures:
        table.add_row(f.group, f.measure, f.value, f.baseline, f.ratio, f.target, f.verdict)
    console.print(table)
    out = ROOT / "benchmarks" / "RESULTS.md"
    write_results(figures, out, started)
    console.print(f"written {out.relative_to(ROOT)} in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
