"""The paper's catalogue of approaches, swept on a process pool (docs/catalogue.md).

Each row of a sweep is one approach direction (a vertex of the geodesic icosphere of the given
level) and one roll: the hand is placed facing the object (:mod:`mansoc.domain.catalogue`),
the contacts start at the fingers' nominal fingertips brought onto the surface, and the
experiment's Conditioning agent runs to its outcome with no hardware and no arm bound (whether
the arm reaches the final hand frame is a column: the catalogue is of the hand's approaches to
the object, wherever the arm stands). A row also carries the paper's measure of a path, the
**integrated error**: the task error integrated over the contacts' travel, ``Σ_k e_{k−1} s_k``
with ``s_k`` the Object Prerogative's step ``k`` (m, the fastest contact's move).

Rows are worked out in chunks by the standard library's :class:`ProcessPoolExecutor` (spawned
workers, each loading the experiment once), written as each chunk finishes
(:class:`mansoc.io.table.CatalogueTable`), so an interrupted sweep keeps every finished row and
a re-run adds only the rest. A worker that dies has its chunk handed to a new pool, up to
:data:`RETRIES` times; after that its rows are written with status ``failed``.

Every decision inside a row is the conditioning's own, so a row is the same on every machine
and in any worker; only ``wall_s`` varies.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import hashlib
import math
import multiprocessing
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mansoc.domain import kernels
from mansoc.domain.catalogue import (
    approach_sphere,
    hand_placement,
    palm_clear,
    roll_angles,
    start_points,
)
from mansoc.domain.geometry import Transform
from mansoc.errors import ConfigError
from mansoc.experiment.loading import Experiment, load
from mansoc.experiment.wiring import condition
from mansoc.io.table import CatalogueTable
from mansoc.society.blackboard import Entry

__all__ = [
    "CHUNK",
    "RETRIES",
    "Sweep",
    "SweepResult",
    "condition_approach",
    "sweep",
]

CHUNK = 8
"""Rows per task handed to a worker (and per part written)."""

RETRIES = 2
"""How many times a chunk whose worker died is handed out again."""


@dataclass(frozen=True)
class Sweep:
    """What to sweep: the experiment file, the icosphere's level and the rolls per direction."""

    config: Path
    level: int = 2
    rolls: int = 4

    def directions(self) -> np.ndarray:
        return approach_sphere(self.level)[0]

    @property
    def size(self) -> int:
        return len(self.directions()) * self.rolls

    def manifest(self) -> dict[str, Any]:
        return {
            "config": str(self.config.resolve()),
            "config_sha256": hashlib.sha256(self.config.read_bytes()).hexdigest(),
            "level": self.level,
            "rolls": self.rolls,
            "rows": self.size,
        }

    def row_keys(self, index: int) -> tuple[int, int]:
        """The approach's and the roll's index of row ``index``."""
        return divmod(index, self.rolls)


@dataclass(frozen=True)
class SweepResult:
    rows: int  # in the table now
    added: int  # by this run
    retried: int  # chunks handed out again after a worker died
    wall_s: float


def _pose(frame: Transform | None) -> list[float] | None:
    if frame is None:
        return None
    return [*map(float, frame.translation), *map(float, frame.quaternion_xyzw)]


def check_catalogue_experiment(exp: Experiment) -> None:
    """A catalogue needs a hand and a finger on every contact (ConfigError otherwise)."""
    if exp.hand is None:
        raise ConfigError("a catalogue places a hand: the experiment has none", path=str(exp.path))
    if any(f is None for f in exp.contact_fingers):
        raise ConfigError(
            "a catalogue starts every contact at a finger: give each contact its finger",
            path=str(exp.path),
            field="contacts",
        )


def condition_approach(
    exp: Experiment, direction: np.ndarray, roll: float, index: int = 0, rolls: int = 1
) -> dict[str, Any]:
    """One row: the hand placed for ``direction`` and ``roll`` (rad), conditioned."""
    t0 = time.perf_counter()
    hand = exp.hand
    assert hand is not None
    frame = hand_placement(hand, direction, roll)
    tips = start_points(hand, frame, exp.obj.surface)
    names = hand.model.finger_names
    points = np.array([tips[names.index(f)] for f in exp.contact_fingers if f is not None])
    start = exp.contacts.relocated(np.arange(len(points)), points)
    report0 = start.evaluate(exp.task)
    row: dict[str, Any] = {
        "index": index,
        "approach_index": index // rolls,
        "roll_index": index % rolls,
        "approach_x": float(direction[0]),
        "approach_y": float(direction[1]),
        "approach_z": float(direction[2]),
        "roll_deg": math.degrees(roll),
        "error_initial": float(report0.error),
        "task_scale_initial": _finite(start.task_scale(exp.task)),
        "kernels": "compiled" if kernels.enabled() else "numpy",
        "hand_start": _pose(frame),
    }
    if not palm_clear(exp.obj.surface, hand, frame, exp.models.clearance):
        row.update(
            status="blocked",
            reason="the palm is inside the object",
            iterations=0,
            wall_s=time.perf_counter() - t0,
        )
        return row
    models = dataclasses.replace(exp.models, start=start, hand_frame=frame, arm=None)
    variant = dataclasses.replace(exp, models=models)
    integral = [0.0, float(report0.error)]  # Σ e_{k-1} s_k, the last error

    def on_write(entry: Entry) -> None:
        if entry.key == "task_error":
            integral[0] += integral[1] * float(entry.value.step)
            integral[1] = float(entry.value.error)
        elif entry.key == "hand_frame":
            final[0] = entry.value

    final: list[Any] = [None]
    outcome, cs = condition(variant, on_write)
    frame_end = frame if final[0] is None else _frame_of(final[0])
    at_end = dataclasses.replace(variant, models=dataclasses.replace(models, hand_frame=frame_end))
    reaches = at_end.finger_reaches(cs)
    arm = exp.models.arm
    row.update(
        status=outcome.status,
        reason=outcome.reason,
        iterations=outcome.iterations,
        error_final=float(cs.evaluate(exp.task).error),
        task_scale_final=_finite(cs.task_scale(exp.task)),
        integrated_error=integral[0],
        arm_reaches=None if arm is None else bool(arm.reaches(frame_end)),
        fingers_reaching=sum(1 for r in reaches if r.reachable),
        wall_s=time.perf_counter() - t0,
        hand_final=_pose(frame_end),
        sites_final=[float(x) for x in cs.sites],
    )
    return row


def _frame_of(state: Any) -> Transform:
    return Transform.from_quaternion(state.quaternion_xyzw, state.position)


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


# The worker's experiment, loaded once by the pool's initializer.
_WORKER: dict[str, Any] = {}


def _init_worker(config: str, level: int, rolls: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it keeps the rows
    exp = load(Path(config), progress=False)
    check_catalogue_experiment(exp)
    _WORKER.update(exp=exp, sweep=Sweep(Path(config), level, rolls))


def _run_chunk(indices: Sequence[int]) -> list[dict[str, Any]]:
    exp: Experiment = _WORKER["exp"]
    spec: Sweep = _WORKER["sweep"]
    directions = spec.directions()
    rolls = roll_angles(spec.rolls)
    out = []
    for index in indices:
        a, r = spec.row_keys(index)
        out.append(condition_approach(exp, directions[a], float(rolls[r]), index, spec.rolls))
    return out


def _failed(spec: Sweep, indices: Sequence[int], reason: str) -> list[dict[str, Any]]:
    directions = spec.directions()
    rolls = roll_angles(spec.rolls)
    rows = []
    for index in indices:
        a, r = spec.row_keys(index)
        rows.append(
            {
                "index": index,
                "approach_index": a,
                "roll_index": r,
                "approach_x": float(directions[a][0]),
                "approach_y": float(directions[a][1]),
                "approach_z": float(directions[a][2]),
                "roll_deg": math.degrees(float(rolls[r])),
                "status": "failed",
                "reason": reason,
                "iterations": 0,
            }
        )
    return rows


def _chunks(indices: Sequence[int], size: int) -> Iterator[tuple[int, ...]]:
    for k in range(0, len(indices), size):
        yield tuple(indices[k : k + size])


def sweep(
    spec: Sweep,
    out: Path,
    *,
    workers: int,
    chunk: int = CHUNK,
    progress: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Run every row of ``spec`` not yet in ``out``'s table on ``workers`` processes;
    ``progress(done, total)`` after each chunk."""
    t0 = time.perf_counter()
    exp = load(spec.config, progress=False)  # refuse a bad config before any worker starts
    check_catalogue_experiment(exp)
    table = CatalogueTable(out, spec.manifest())
    done = table.done()
    todo = [i for i in range(spec.size) if i not in done]
    added = retried = 0
    attempts: dict[tuple[int, ...], int] = {}
    pending = list(_chunks(todo, chunk))
    if progress is not None:
        progress(len(done), spec.size)
    context = multiprocessing.get_context("spawn")
    while pending:
        with cf.ProcessPoolExecutor(
            max_workers=workers,
            mp_context=context,
            initializer=_init_worker,
            initargs=(str(spec.config), spec.level, spec.rolls),
        ) as pool:
            futures = {pool.submit(_run_chunk, c): c for c in pending}
            pending = []
            try:
                for future in cf.as_completed(futures):
                    c = futures[future]
                    try:
                        rows = future.result()
                    except cf.process.BrokenProcessPool:
                        attempts[c] = attempts.get(c, 0) + 1
                        if attempts[c] > RETRIES:
                            rows = _failed(spec, c, "its worker died on every attempt")
                        else:
                            pending.append(c)
                            retried += 1
                            continue
                    table.add(rows)
                    added += len(rows)
                    if progress is not None:
                        progress(len(done) + added, spec.size)
            except KeyboardInterrupt:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    return SweepResult(len(table.done()), added, retried, time.perf_counter() - t0)
