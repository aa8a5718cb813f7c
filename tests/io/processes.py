"""Real processes for integration tests: ``mansoc`` subprocesses that never outlive a test."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = ["kill_spawned", "mansoc", "mansoc_run", "proxies_of", "proxy_counts", "stop"]

_SPAWNED: list[subprocess.Popen[str]] = []


def _env(cache: Path) -> dict[str, str]:
    return {**os.environ, "MANSOC_CACHE_DIR": str(cache)}


def mansoc(*args: str, cache: Path, **kw: Any) -> subprocess.Popen[str]:
    p = subprocess.Popen(
        [sys.executable, "-m", "mansoc.cli", *args],
        env=_env(cache),
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        **kw,
    )
    _SPAWNED.append(p)
    return p


def mansoc_run(config: Path, out: Path, *extra: str, cache: Path) -> subprocess.Popen[str]:
    """``mansoc run CONFIG --out OUT -q --no-figure EXTRA...``, quiet and figureless as the
    tests read the files."""
    return mansoc("run", str(config), "--out", str(out), "-q", "--no-figure", *extra, cache=cache)


def kill_spawned() -> None:
    """Kill and reap whatever :func:`mansoc` started (SIGCONT first: it may be stopped)."""
    while _SPAWNED:
        p = _SPAWNED.pop()
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(p.pid, signal.SIGCONT)
            p.kill()
        p.communicate(timeout=10)


def stop(*procs: subprocess.Popen[str]) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.communicate(timeout=10)


def proxies_of(port: int, device: str = ".*") -> list[int]:
    """PIDs of proxy processes (any, or one device) connected to loopback ``port``."""
    out = subprocess.run(
        ["pgrep", "-f", f"mansoc.cli proxy {device} .*127.0.0.1:{port}"],
        capture_output=True,
        text=True,
        check=False,
    )
    return [int(x) for x in out.stdout.split()]


def proxy_counts(log: Path) -> tuple[int, int, int]:
    """A proxy's last words in its log: the commands it executed, rejected and denied."""
    found = re.search(
        r"stopped \((\d+) commands executed, (\d+) rejected, (\d+) denied\)", log.read_text()
    )
    assert found, log.read_text()
    executed, rejected, denied = (int(x) for x in found.groups())
    return executed, rejected, denied
