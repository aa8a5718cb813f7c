"""On-disk cache of workspace models, keyed by a hash of the finger model.

The one place in ``domain`` that touches files: a workspace model is an offline computation the
paper also ran once and stored. Files are ``workspace-<key>.npz`` (uncompressed, so a hit loads
in milliseconds) in ``$MANSOC_CACHE_DIR`` or the user's cache directory; writes are atomic
(a temporary file renamed into place), so a killed build never leaves a corrupt entry, and a
corrupt or mismatching entry is rebuilt rather than trusted.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np
import platformdirs
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from mansoc.domain.finger import FingerModel
from mansoc.domain.workspace import (
    DEFAULT_BIN,
    DEFAULT_SAMPLES,
    WorkspaceModel,
    build_workspace,
    workspace_key,
)

__all__ = [
    "CACHE_ENV",
    "cache_path",
    "default_cache_dir",
    "load_entry",
    "load_or_build",
    "save_atomically",
]

CACHE_ENV = "MANSOC_CACHE_DIR"


def default_cache_dir() -> Path:
    """``$MANSOC_CACHE_DIR`` if set, else ``<user cache dir>/mansoc/workspace``."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    return Path(platformdirs.user_cache_dir("mansoc")) / "workspace"


def cache_path(key: str, cache_dir: Path | None = None) -> Path:
    return (cache_dir or default_cache_dir()) / f"workspace-{key[:32]}.npz"


def load_entry(path: Path, key: str, names: tuple[str, ...]) -> dict[str, np.ndarray] | None:
    """The arrays ``names`` of the cache entry at ``path`` if it is there, readable and made
    for ``key``; None otherwise (a corrupt or mismatching entry is rebuilt, never trusted)."""
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["key"]) != key:
                return None
            return {name: np.array(data[name]) for name in names}
    except (OSError, KeyError, ValueError):
        return None


def _load(path: Path, key: str) -> WorkspaceModel | None:
    data = load_entry(path, key, ("origin", "bin_size", "index", "joints"))
    if data is None:
        return None
    return WorkspaceModel(
        key=key,
        origin=data["origin"],
        bin_size=float(data["bin_size"]),
        index=data["index"],
        joints=data["joints"],
    )


def save_atomically(path: Path, **arrays: np.ndarray) -> None:
    """``arrays`` as the uncompressed ``.npz`` at ``path``, written to a temporary file beside
    it and renamed into place: a killed write never leaves a corrupt entry."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-", suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _store(path: Path, model: WorkspaceModel) -> None:
    save_atomically(
        path,
        key=np.array(model.key),
        origin=model.origin,
        bin_size=np.array(model.bin_size),
        index=model.index,
        joints=model.joints,
    )


def load_or_build(
    finger: FingerModel,
    bin_size: float = DEFAULT_BIN,
    *,
    cache_dir: Path | None = None,
    samples: int = DEFAULT_SAMPLES,
    progress: bool = True,
    label: str = "finger",
) -> tuple[WorkspaceModel, bool]:
    """The cached workspace model of ``finger``, building it on a miss. Returns ``(model, hit)``."""
    key = workspace_key(finger, bin_size, samples)
    path = cache_path(key, cache_dir)
    cached = _load(path, key)
    if cached is not None:
        return cached, True
    console = Console(stderr=True)
    with Progress(
        TextColumn(f"[bold]workspace model[/] {label}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
        console=console,
        transient=True,
        disable=not (progress and console.is_terminal),
    ) as bar:
        task = bar.add_task("build", total=None)

        def advance(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        model = build_workspace(finger, bin_size, samples=samples, on_progress=advance)
    # An unwritable cache costs a rebuild next time, never the run.
    with contextlib.suppress(OSError):
        _store(path, model)
    return model, False
