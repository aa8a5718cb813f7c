"""A fork server for `make mutation`: pytest runs for mutants without paying for the imports.

Each mutant is tested by a fresh pytest process (a mutant must not see another's modules), and
most of such a process's start is importing numpy, scipy, Hypothesis and pytest itself — about
as long as the tests a mutant usually needs. This process imports those once (never ``mansoc``
or the tests: they are what a mutant changes) and then, for each request, forks a child that
runs ``pytest.main`` in the request's directory and environment, as ``python -m pytest`` there
would: the directory first on ``sys.path``, so that its copy of the package is the one
imported. The child is its own session, so a timeout kills it and whatever it started.

Protocol, one JSON object per line: on stdin ``{"cwd": ..., "env": {...}, "args": [...],
"timeout": seconds}``; on stdout ``{"failed": bool}`` — true when pytest's exit code is not
0 or the run outlived its timeout. End of input ends the server.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import signal
import sys
import time
from typing import Any

__all__ = ["PRELOADED", "serve"]

PRELOADED = (
    "numpy",
    "scipy.linalg",
    "scipy.optimize",
    "scipy.sparse",
    "scipy.spatial",
    "scipy.interpolate",
    "scipy.spatial.transform",
    "highspy",
    "hypothesis",
    "hypothesis.extra.numpy",
    "pydantic",
    "yaml",
    "pytest",
    "_pytest.python",
)
"""Imported once by the server: third-party modules whose state no test depends on at import
(no environment variable of the tests' is read by them when imported)."""


def _child(request: dict[str, Any]) -> None:
    """In the forked child: become the pytest run of ``request`` and exit with its code."""
    os.setsid()
    devnull = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(devnull, fd)
    code = 1
    try:
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        sys.dont_write_bytecode = bool(os.environ.get("PYTHONDONTWRITEBYTECODE"))
        here = os.path.dirname(os.path.abspath(__file__))
        sys.path[:] = [request["cwd"], *(p for p in sys.path if p not in ("", here))]
        import pytest

        code = int(pytest.main(list(request["args"])))
    finally:
        os._exit(code)


def _run(request: dict[str, Any]) -> bool:
    """Fork the run of ``request``; whether it failed or timed out."""
    pid = os.fork()
    if pid == 0:
        _child(request)
    deadline = time.monotonic() + float(request["timeout"])
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status) != 0
        if time.monotonic() > deadline:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return True
        time.sleep(0.01)


def serve() -> None:
    """Answer requests from stdin until it closes."""
    for name in PRELOADED:
        with contextlib.suppress(ImportError):
            importlib.import_module(name)
    for line in sys.stdin:
        if line.strip():
            failed = _run(json.loads(line))
            sys.stdout.write(json.dumps({"failed": failed}) + "\n")
            sys.stdout.flush()


if __name__ == "__main__":
    serve()
