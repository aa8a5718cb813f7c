"""A pytest plugin for `make mutation`: which test executes which line of the maths modules.

Loaded with ``-p benchmarks.mutation_coverage`` and ``MANSOC_MUTATION_COVERAGE=<out.json>``, it
starts Coverage.py before any test module imports ``mansoc``, switches the coverage context to
each test's node id around its setup, call and teardown, and at the end writes, for every line
of ``mansoc/domain`` that ran, the node ids that ran it (``""`` for the lines run outside any
test: the modules' import — definitions, defaults, constants). Each test's duration goes in too,
so that a mutant's tests can run fastest first.

A mutant can only change what a test does if that test executes the mutated line: before its
first execution the program is the same. So ``benchmarks/mutation.py`` runs against each mutant
only the tests that execute its line, and every test of the module when the line ran at import.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Generator
from pathlib import Path
from typing import Any

import coverage
import pytest

__all__ = ["ENV"]

ENV = "MANSOC_MUTATION_COVERAGE"
_SOURCE = "mansoc/domain"

_durations: dict[str, float] = {}
# Started on import, which ``-p`` makes come before the conftest files import anything.
_cov: coverage.Coverage | None = None
if os.environ.get(ENV):
    _cov = coverage.Coverage(data_file=None, source=[_SOURCE], branch=False)
    _cov.start()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Generator[Any]:
    if _cov is None:
        return (yield)
    _cov.switch_context(item.nodeid)
    t0 = time.perf_counter()
    try:
        return (yield)
    finally:
        _durations[item.nodeid] = time.perf_counter() - t0
        _cov.switch_context("")


def pytest_unconfigure(config: pytest.Config) -> None:
    global _cov
    if _cov is None:
        return
    _cov.stop()
    data = _cov.get_data()
    root = Path.cwd().resolve()
    lines: dict[str, dict[str, list[str]]] = {}
    for name in data.measured_files():
        path = Path(name).resolve()
        if not path.is_relative_to(root):
            continue
        by_line = data.contexts_by_lineno(name)
        lines[str(path.relative_to(root))] = {str(k): sorted(v) for k, v in by_line.items()}
    Path(os.environ[ENV]).write_text(json.dumps({"lines": lines, "durations": _durations}))
    _cov = None
