"""The paper's catalogue of approaches, swept on a process pool (docs/catalogue.md).

Each row of a sweep is one approach direction (a vertex of the geodesic icosphere of the given
level) and one roll: the hand is placed facing the object (:mod:`mansoc.domain.catalogue`),
the contacts start at the fingers' nominal fingertips brought onto the surface, and the
experiment's Conditioning agent runs to its outcome with no hardware and no arm bound (whether
the arm reaches the final hand frame is a column: the catalogue is of the hand's approaches to
the object, wherever the arm stands). A row also carries the paper's measure of a path, the
**integrated error**: the task error integrated over the contacts' travel, ``Σ_k e_{k−1} s_k``
with ``s_k`` the Object Prerogative's step ``k`` (m, the fastest contact's move).

A **basin map** (``Sweep(basins=(nu, nv))``) is the paper's "portion of the object's surface
which is upstream of a solution" drawn for one contact: the experiment's one free contact
(fig4's, fig5's moving one) started at each node of a grid over ``(u, v)``, conditioned, and
where it ended (:func:`condition_site`), in ``DIR/basins.parquet``.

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
    placed_contacts,
    roll_angles,
)
from mansoc.domain.geometry import Transform
from mansoc.errors import ConfigError
from mansoc.experiment.loading import Experiment, load
from mansoc.experiment.wiring import condition
from mansoc.io.table import CatalogueTable
from mansoc.society.blackboard import Entry

__all__ = [
    "BASIN_HALF_HEIGHT",
    "CHUNK",
    "RETRIES",
    "Sweep",
    "SweepResult",
    "basin_sites",
    "check",
    "condition_approach",
    "condition_site",
    "failed_rows",
    "released",
    "rows_of",
    "sweep",
]

CHUNK = 8
"""Rows per task handed to a worker (and per part written)."""

RETRIES = 2
"""How many times a chunk whose worker died is handed out again."""


@dataclass(frozen=True)
class Sweep:
    """What to sweep: the experiment file, the icosphere's level and the rolls per direction;
    or, with ``basins = (nu, nv)``, a basin map: the released contact started at each node of
    an ``nu × nv`` grid over ``(u, v)`` (:func:`basin_sites`)."""

    config: Path
    level: int = 2
    rolls: int = 4
    basins: tuple[int, int] | None = None

    @property
    def table(self) -> str:
        return "catalogue" if self.basins is None else "basins"

    def directions(self) -> np.ndarray:
        return approach_sphere(self.level)[0]

    @property
    def size(self) -> int:
        if self.basins is not None:
            return self.basins[0] * self.basins[1]
        return (10 * (1 << 2 * self.level) + 2) * self.rolls  # the icosphere: 10·4^L + 2 vertices

    def manifest(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "config": str(self.config.resolve()),
            "config_sha256": hashlib.sha256(self.config.read_bytes()).hexdigest(),
            "rows": self.size,
        }
        if self.basins is None:
            out.update(level=self.level, rolls=self.rolls)
        else:
            out.update(grid=list(self.basins))
        return out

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


class _Integral:
    """The integrated error ``Σ_k e_{k−1} s_k`` of a run, fed its blackboard writes."""

    def __init__(self, error: float) -> None:
        self.total = 0.0
        self.last = error

    def __call__(self, entry: Entry) -> None:
        if entry.key == "task_error":
            self.total += self.last * float(entry.value.step)
            self.last = float(entry.value.error)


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
    start = placed_contacts(exp.contacts, exp.contact_fingers, hand, frame)
    report0 = start.evaluate(exp.task)
    row: dict[str, Any] = {
        **_approach_key(index, rolls, direction, roll),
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
    integral = _Integral(float(report0.error))
    final: list[Any] = [None]

    def on_write(entry: Entry) -> None:
        integral(entry)
        if entry.key == "hand_frame":
            final[0] = entry.value

    outcome, cs = condition(variant, on_write)
    state = final[0]
    frame_end = (
        frame if state is None else Transform.from_quaternion(state.quaternion_xyzw, state.position)
    )
    at_end = dataclasses.replace(variant, models=dataclasses.replace(models, hand_frame=frame_end))
    reaches = at_end.finger_reaches(cs)
    arm = exp.models.arm
    row.update(
        status=outcome.status,
        reason=outcome.reason,
        iterations=outcome.iterations,
        error_final=float(cs.evaluate(exp.task).error),
        task_scale_final=_finite(cs.task_scale(exp.task)),
        integrated_error=integral.total,
        arm_reaches=None if arm is None else bool(arm.reaches(frame_end)),
        fingers_reaching=sum(1 for r in reaches if r.reachable),
        wall_s=time.perf_counter() - t0,
        hand_final=_pose(frame_end),
        sites_final=[float(x) for x in cs.sites],
    )
    return row


BASIN_HALF_HEIGHT = 2.0
"""An infinite cylinder's basin map spans ``v`` within this many ρ of its middle."""


def released(exp: Experiment) -> int:
    """The one free contact a basin map releases (ConfigError unless there is exactly one)."""
    free = [i for i, f in enumerate(exp.models.free) if f]
    if len(free) != 1:
        raise ConfigError(
            f"a basin map releases one contact: the experiment has {len(free)} free"
            " (fix the others)",
            path=str(exp.path),
            field="contacts",
        )
    if exp.obj.surface.shape_name == "mesh":
        raise ConfigError("a basin map is a grid over (u, v): a mesh has none", path=str(exp.path))
    return free[0]


def basin_sites(exp: Experiment, nu: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """The grid's ``u`` (``nu`` round the surface, from 0) and ``v`` (``nv`` over its range,
    ends included; an infinite cylinder's within :data:`BASIN_HALF_HEIGHT` ρ, a sphere's
    within 80° of the equator)."""
    u = np.array([2.0 * math.pi * k / nu for k in range(nu)])
    lo, hi = exp.obj.surface.v_range()
    if exp.obj.surface.shape_name == "sphere":
        lo, hi = -math.radians(80.0), math.radians(80.0)
    elif not (math.isfinite(lo) and math.isfinite(hi)):
        lo, hi = -BASIN_HALF_HEIGHT * exp.obj.torque_scale, BASIN_HALF_HEIGHT * exp.obj.torque_scale
    v = np.array([0.5 * (lo + hi)]) if nv == 1 else np.linspace(lo, hi, nv)
    return u, v


def condition_site(
    exp: Experiment, u: float, v: float, index: int = 0, nv: int = 1
) -> dict[str, Any]:
    """One basin row: the released contact started at ``(u, v)``, conditioned."""
    t0 = time.perf_counter()
    i = released(exp)
    us, vs = exp.contacts.u.copy(), exp.contacts.v.copy()
    us[i], vs[i] = u, v
    start = exp.contacts.moved(us, vs)
    report0 = start.evaluate(exp.task)
    variant = dataclasses.replace(exp, models=dataclasses.replace(exp.models, start=start))
    integral = _Integral(float(report0.error))
    outcome, cs = condition(variant, integral)
    p = cs.frame.p[i]
    return {
        **_site_key(index, nv),
        "u_start_deg": math.degrees(u),
        "v_start": float(v),
        "u_end_deg": math.degrees(float(cs.u[i])) % 360.0,
        "v_end": float(cs.v[i]),
        "x_end": float(p[0]),
        "y_end": float(p[1]),
        "z_end": float(p[2]),
        "status": outcome.status,
        "reason": outcome.reason,
        "iterations": outcome.iterations,
        "error_initial": float(report0.error),
        "error_final": float(cs.evaluate(exp.task).error),
        "integrated_error": integral.total,
        "wall_s": time.perf_counter() - t0,
        "kernels": "compiled" if kernels.enabled() else "numpy",
    }


def _approach_key(index: int, rolls: int, direction: np.ndarray, roll: float) -> dict[str, Any]:
    """The columns that name an approach row."""
    return {
        "index": index,
        "approach_index": index // rolls,
        "roll_index": index % rolls,
        "approach_x": float(direction[0]),
        "approach_y": float(direction[1]),
        "approach_z": float(direction[2]),
        "roll_deg": math.degrees(roll),
    }


def _site_key(index: int, nv: int) -> dict[str, Any]:
    """The columns that name a basin row (its grid node)."""
    return {"index": index, "u_index": index // nv, "v_index": index % nv}


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


# The worker's experiment, loaded once by the pool's initializer.
_WORKER: dict[str, Any] = {}


def check(spec: Sweep, exp: Experiment) -> None:
    """Refuse a sweep the experiment cannot have (ConfigError)."""
    if spec.basins is None:
        check_catalogue_experiment(exp)
    else:
        released(exp)


def _init_worker(spec: Sweep) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it keeps the rows
    exp = load(spec.config, progress=False)
    check(spec, exp)
    _WORKER.update(exp=exp, sweep=spec)


def rows_of(exp: Experiment, spec: Sweep, indices: Sequence[int]) -> list[dict[str, Any]]:
    """The rows ``indices`` of ``spec`` (in this process)."""
    out = []
    if spec.basins is not None:
        u, v = basin_sites(exp, *spec.basins)
        nv = spec.basins[1]
        for index in indices:
            iu, iv = divmod(index, nv)
            out.append(condition_site(exp, float(u[iu]), float(v[iv]), index, nv))
        return out
    directions = spec.directions()
    rolls = roll_angles(spec.rolls)
    for index in indices:
        a, r = spec.row_keys(index)
        out.append(condition_approach(exp, directions[a], float(rolls[r]), index, spec.rolls))
    return out


def _run_chunk(indices: Sequence[int]) -> list[dict[str, Any]]:
    return rows_of(_WORKER["exp"], _WORKER["sweep"], indices)


def failed_rows(spec: Sweep, indices: Sequence[int], reason: str) -> list[dict[str, Any]]:
    """The rows of ``indices`` whose conditioning never came back (status ``failed``)."""
    lost = {"status": "failed", "reason": reason, "iterations": 0}
    if spec.basins is not None:
        return [{**_site_key(i, spec.basins[1]), **lost} for i in indices]
    directions = spec.directions()
    rolls = roll_angles(spec.rolls)
    return [
        {**_approach_key(i, spec.rolls, directions[a], float(rolls[r])), **lost}
        for i in indices
        for a, r in [spec.row_keys(i)]
    ]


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
    ray_address: str | None = None,
) -> SweepResult:
    """Run every row of ``spec`` not yet in ``out``'s table on ``workers`` processes — or, with
    ``ray_address``, as Ray tasks on that cluster (:mod:`mansoc.experiment.cluster`);
    ``progress(done, total)`` after each chunk."""
    t0 = time.perf_counter()
    exp = load(spec.config, progress=False)  # refuse a bad config before any worker starts
    check(spec, exp)
    table = CatalogueTable(out, spec.manifest(), spec.table)
    done = table.done()
    todo = [i for i in range(spec.size) if i not in done]
    added = retried = 0
    attempts: dict[tuple[int, ...], int] = {}
    pending = list(_chunks(todo, chunk))
    if progress is not None:
        progress(len(done), spec.size)
    if ray_address is not None:
        from mansoc.experiment.cluster import ray_chunks

        def ray_progress(rows: int) -> None:
            if progress is not None:
                progress(len(done) + rows, spec.size)

        added = ray_chunks(spec, table, pending, ray_address, ray_progress)
        pending = []
    context = multiprocessing.get_context("spawn")
    while pending:
        with cf.ProcessPoolExecutor(
            max_workers=workers,
            mp_context=context,
            initializer=_init_worker,
            initargs=(spec,),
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
                            rows = failed_rows(spec, c, "its worker died on every attempt")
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
                table.rebuild()  # the interrupt may have come between a part and the table
                raise
    return SweepResult(len(table.done()), added, retried, time.perf_counter() - t0)
