"""A catalogue's table on disk: Parquet written in chunks, atomically, resumable.

A sweep's rows arrive a chunk at a time, from whichever worker finished. Each chunk is written
as its own Parquet file under ``DIR/parts/<table>/`` (to a temporary name, then renamed: a killed
writer leaves no half-written part), and ``DIR/catalogue.parquet`` — every part's rows, sorted
by their ``index`` — is then written again the same way, so a reader never finds it half
written (``DIR/basins.parquet`` likewise for a basin map). ``DIR/catalogue.json``, the sweep's
manifest (config, its hash, level, rolls), says
which sweep the rows belong to: a re-run of the same sweep reads the parts, skips the rows it
has and adds the rest; a different sweep into the same directory is refused.

The column types are fixed (:data:`SCHEMA`), so tables from different runs and machines
concatenate and compare.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from mansoc.errors import ConfigError

__all__ = ["BASINS", "MANIFEST", "SCHEMA", "TABLE", "CatalogueTable", "ranked", "read_table"]

TABLE = "catalogue.parquet"
MANIFEST = "catalogue.json"
_PARTS = "parts"

_POSE = pa.list_(pa.float64(), 7)  # position (m) and quaternion (x, y, z, w)

SCHEMA = pa.schema(
    [
        ("index", pa.int32()),
        ("approach_index", pa.int32()),
        ("roll_index", pa.int32()),
        ("approach_x", pa.float64()),
        ("approach_y", pa.float64()),
        ("approach_z", pa.float64()),
        ("roll_deg", pa.float64()),
        ("status", pa.string()),
        ("reason", pa.string()),
        ("iterations", pa.int32()),
        ("error_initial", pa.float64()),
        ("error_final", pa.float64()),
        ("task_scale_initial", pa.float64()),
        ("task_scale_final", pa.float64()),
        ("integrated_error", pa.float64()),
        ("arm_reaches", pa.bool_()),
        ("fingers_reaching", pa.int32()),
        ("wall_s", pa.float64()),
        ("kernels", pa.string()),
        ("hand_start", _POSE),
        ("hand_final", _POSE),
        ("sites_final", pa.list_(pa.float64())),
    ]
)
"""The catalogue's columns (docs/catalogue.md): nullable where a blocked approach has none."""

BASINS = pa.schema(
    [
        ("index", pa.int32()),
        ("u_index", pa.int32()),
        ("v_index", pa.int32()),
        ("u_start_deg", pa.float64()),
        ("v_start", pa.float64()),
        ("u_end_deg", pa.float64()),
        ("v_end", pa.float64()),
        ("x_end", pa.float64()),
        ("y_end", pa.float64()),
        ("z_end", pa.float64()),
        ("status", pa.string()),
        ("reason", pa.string()),
        ("iterations", pa.int32()),
        ("error_initial", pa.float64()),
        ("error_final", pa.float64()),
        ("integrated_error", pa.float64()),
        ("wall_s", pa.float64()),
        ("kernels", pa.string()),
    ]
)
"""A basin map's columns: where the released contact started and where it ended."""


def _write_atomically(table: pa.Table, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def ranked(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The rows that were conditioned (not blocked, not failed), best first: the lowest final
    error, then integrated error, then the fewest iterations, then the lowest index."""
    done = [
        r for r in rows if r["status"] not in ("blocked", "failed") and r["error_final"] is not None
    ]
    return sorted(
        done, key=lambda r: (r["error_final"], r["integrated_error"], r["iterations"], r["index"])
    )


def read_table(directory: Path, name: str = "catalogue") -> pa.Table:
    """The table ``name`` (``catalogue`` or ``basins``) in ``directory`` (ConfigError when
    there is none)."""
    path = directory / f"{name}.parquet"
    if not path.is_file():
        raise ConfigError(f"{directory}: no {name} here ({path.name} is missing)")
    return pq.read_table(path)


class CatalogueTable:
    """The table of one sweep in ``directory``: :meth:`done` rows, :meth:`add` a chunk.
    ``name`` is the table's (``catalogue``: :data:`SCHEMA`; ``basins``: :data:`BASINS`)."""

    def __init__(
        self, directory: Path, manifest: Mapping[str, Any], name: str = "catalogue"
    ) -> None:
        self.directory = directory
        self.name = name
        self.schema = BASINS if name == "basins" else SCHEMA
        self.parts = directory / _PARTS / name
        self.manifest = dict(manifest)
        path = directory / f"{name}.json"
        if path.is_file():
            try:
                known = json.loads(path.read_text())
            except (OSError, ValueError) as exc:
                raise ConfigError(f"{path}: not a catalogue manifest ({exc})") from None
            differs = [k for k in sorted(self.manifest) if known.get(k) != self.manifest[k]]
            if differs:
                raise ConfigError(
                    f"{directory}: holds a catalogue of another sweep ({', '.join(differs)}"
                    " differ): give another --out"
                )
        self.parts.mkdir(parents=True, exist_ok=True)
        if not path.is_file():
            tmp = path.with_name(f".{path.name}.tmp")
            tmp.write_text(json.dumps(self.manifest, indent=2) + "\n")
            os.replace(tmp, path)

        self._whole = self._from_parts()

    def _part_files(self) -> list[Path]:
        return sorted(self.parts.glob("part-*.parquet"))

    def _from_parts(self) -> pa.Table:
        parts = [pq.read_table(p, schema=self.schema) for p in self._part_files()]
        return _sorted_unique(parts, self.schema)

    def done(self) -> set[int]:
        """The ``index`` of every row written so far."""
        return {int(i) for i in self._whole["index"].to_pylist()}

    def add(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Write ``rows`` as a part, then the whole table again (each atomically); the parts
        are read once, when the table is opened, and the whole is kept from there."""
        if not rows:
            return
        first = min(int(r["index"]) for r in rows)
        part = pa.Table.from_pylist([dict(r) for r in rows], schema=self.schema)
        _write_atomically(part, self.parts / f"part-{first:06d}-{len(rows):04d}.parquet")
        self._whole = _sorted_unique([self._whole, part], self.schema)
        self._write()

    def rebuild(self) -> None:
        """The table's file again from every part on disk (after an interrupted :meth:`add`)."""
        self._whole = self._from_parts()
        self._write()

    def _write(self) -> None:
        _write_atomically(self._whole, self.directory / f"{self.name}.parquet")
        for stale in self.directory.glob(f".{self.name}.parquet.*.tmp"):  # an interrupted write
            stale.unlink(missing_ok=True)


def _sorted_unique(tables: Sequence[pa.Table], schema: pa.Schema) -> pa.Table:
    """The tables' rows sorted by ``index``, each index once (a retried chunk's rows may have
    been written twice)."""
    whole = pa.concat_tables(tables) if tables else schema.empty_table()
    whole = whole.take(pc.sort_indices(whole, sort_keys=[("index", "ascending")]))
    index = np.asarray(whole["index"].to_numpy(zero_copy_only=False))
    first = np.flatnonzero(np.r_[True, index[1:] != index[:-1]]) if len(index) else index
    return whole.take(pa.array(first))
