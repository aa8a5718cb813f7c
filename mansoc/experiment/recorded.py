"""An experiment started from a catalogue: ``start: {catalogue: DIR}`` (docs/catalogue.md).

``DIR`` is a catalogue (it holds ``catalogue.json``) or a directory of catalogues (each in a
subdirectory). Of those made for the **same object** (the experiment's ``object`` section, a
mesh's file compared by its resolved path), the one whose task is **nearest** wins — the
distance between two tasks is the largest difference between their robustness or load
components, and tasks with different error definitions are never near — the first in name
order among equals. In it, the **best row**: the lowest final error, then the lowest
integrated error, then the fewest iterations, then the lowest index, blocked and failed rows
never. The experiment then starts as that row did: the hand placed for its approach and roll,
each contact at its finger's start (:mod:`mansoc.domain.catalogue`), replacing ``hand.frame``
and the contacts' ``start``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mansoc.config.schema import ExperimentConfig, MeshConfig, load_experiment
from mansoc.domain.catalogue import approach_sphere, roll_angles
from mansoc.errors import ConfigError
from mansoc.io.table import ranked, read_table

__all__ = ["RecordedStart", "recorded_start", "task_distance"]


@dataclass(frozen=True)
class RecordedStart:
    """The approach an experiment starts from, and where it was found."""

    catalogue: Path
    direction: np.ndarray
    roll: float  # rad
    row: dict[str, Any]
    task_distance: float


def _object_key(cfg: ExperimentConfig, path: Path) -> dict[str, Any]:
    key = cfg.object.model_dump()
    if isinstance(cfg.object, MeshConfig):
        key["file"] = str((path.parent / cfg.object.file).resolve())
    return key


def task_distance(a: ExperimentConfig, b: ExperimentConfig) -> float:
    """The largest difference of any robustness or load component (∞ between the distance
    and the paper's error)."""
    if a.task.error != b.task.error:
        return math.inf
    ra, rb = np.array(a.task.robustness), np.array(b.task.robustness)
    la, lb = np.array(a.task.load), np.array(b.task.load)
    return float(max(np.max(np.abs(ra - rb)), np.max(np.abs(la - lb))))


def recorded_start(cfg: ExperimentConfig, path: Path, directory: Path) -> RecordedStart:
    """The best recorded approach for ``cfg`` (at ``path``) among the catalogues in
    ``directory`` (ConfigError when none fits)."""
    where = path.parent / directory
    if (where / "catalogue.json").is_file():
        candidates = [where]
    else:
        candidates = sorted(d for d in where.glob("*") if (d / "catalogue.json").is_file())
    if not candidates:
        raise ConfigError(f"{where}: no catalogue here", path=str(path), field="start.catalogue")
    mine = _object_key(cfg, path)
    found: list[tuple[float, Path]] = []
    manifests: dict[Path, dict[str, Any]] = {}
    for d in candidates:
        manifest = manifests[d] = json.loads((d / "catalogue.json").read_text())
        source = Path(manifest["config"])
        if not source.is_file():
            continue
        theirs = load_experiment(source)
        if _object_key(theirs, source) == mine:
            found.append((task_distance(cfg, theirs), d))
    usable = [f for f in found if math.isfinite(f[0])]
    if not usable:
        raise ConfigError(
            f"{where}: no catalogue of this object and task error",
            path=str(path),
            field="start.catalogue",
        )
    distance, best_dir = min(usable, key=lambda f: (f[0], str(f[1])))
    rows = ranked(read_table(best_dir).to_pylist())
    if not rows:
        raise ConfigError(
            f"{best_dir}: every recorded approach is blocked", path=str(path), field="start"
        )
    row = dict(rows[0])
    manifest = manifests[best_dir]
    direction = approach_sphere(int(manifest["level"]))[0][int(row["approach_index"])]
    roll = float(roll_angles(int(manifest["rolls"]))[int(row["roll_index"])])
    return RecordedStart(best_dir, direction, roll, row, distance)
