"""A catalogue sweep as Ray tasks on a Ray cluster (docs/catalogue.md, *On a Ray cluster*).

The same rows as the process pool's (:mod:`mansoc.experiment.catalogue`), worked out by the
same function (:func:`~mansoc.experiment.catalogue.rows_of`), in the same chunks, written into
the same table as each task's result comes back. Only the scheduling is Ray's: one task per
chunk (``num_cpus=1``), retried by Ray when its worker dies (``max_retries``), cancelled on
Ctrl-C. Each Ray worker process loads the experiment once and keeps it for the chunks it is
given.

The cluster's nodes must have mansoc installed and see the experiment (and any mesh file it
names) at the same path — a shared file system, or the same checkout on each. The driver's
``MANSOC_CACHE_DIR`` and ``MANSOC_KERNELS``, if set, go to the workers in the job's runtime
environment.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mansoc.errors import ConfigError
from mansoc.experiment.catalogue import RETRIES, Sweep, failed_rows, rows_of
from mansoc.experiment.loading import Experiment, load
from mansoc.io.table import CatalogueTable

__all__ = ["local_token", "ray_chunks"]

_ENV = ("MANSOC_CACHE_DIR", "MANSOC_KERNELS")

# The experiment a Ray worker process loaded, by the sweep it belongs to.
_LOADED: dict[Sweep, Experiment] = {}


def local_token(home: Path) -> Path | None:
    """A new Ray authentication token in ``home/.ray/auth_token`` (``ray get-auth-token
    --generate`` with ``HOME`` there), for a local cluster of one's own — the tests' and the
    benchmarks' — whose head and clients then read it from ``RAY_AUTH_TOKEN_PATH``; None with
    a Ray that has no token authentication (before 2.5x)."""
    home.mkdir(parents=True, exist_ok=True)
    ray = str(Path(sys.executable).parent / "ray")
    subprocess.run(
        [ray, "get-auth-token", "--generate"],
        capture_output=True, env={**os.environ, "HOME": str(home)}, timeout=60, check=False,
    )  # fmt: skip
    token = home / ".ray" / "auth_token"
    return token if token.exists() else None


def _chunk(spec: Sweep, indices: Sequence[int]) -> list[dict[str, Any]]:
    exp = _LOADED.get(spec)
    if exp is None:
        exp = _LOADED[spec] = load(spec.config, progress=False)
    return rows_of(exp, spec, indices)


def ray_chunks(
    spec: Sweep,
    table: CatalogueTable,
    chunks: list[tuple[int, ...]],
    address: str,
    progress: Callable[[int], None] | None = None,
) -> int:
    """Run ``chunks`` of ``spec`` as Ray tasks on the cluster at ``address`` (``auto``: the
    one this machine belongs to), adding each result to ``table``; the rows added.
    ``progress(rows)`` after each chunk."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray needs Ray: pip install 'mansoc[cluster]'") from None

    env = {k: os.environ[k] for k in _ENV if k in os.environ}
    ray.init(
        address=address,
        runtime_env={"env_vars": env} if env else None,
        log_to_driver=False,
        logging_level=logging.WARNING,
    )
    try:
        task = ray.remote(num_cpus=1, max_retries=RETRIES)(_chunk)
        of = {task.remote(spec, c): c for c in chunks}
        waiting = list(of)
        added = 0
        try:
            while waiting:
                ready, waiting = ray.wait(waiting, num_returns=1)
                try:
                    rows = ray.get(ready[0])
                except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError):
                    rows = failed_rows(spec, of[ready[0]], "its worker died on every attempt")
                table.add(rows)
                added += len(rows)
                if progress is not None:
                    progress(added)
        except KeyboardInterrupt:
            for ref in waiting:
                ray.cancel(ref, force=True)
            table.rebuild()
            raise
        return added
    finally:
        ray.shutdown()
