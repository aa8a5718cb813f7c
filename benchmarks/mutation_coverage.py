"""A pytest plugin for `make mutation`: which test executes which line of the maths modules.

Loaded with ``-p benchmarks.mutation_coverage`` and ``MANSOC_MUTATION_COVERAGE=<out.json>``, it
starts Coverage.py before any test module imports ``mansoc``, switches the coverage context to
each test's node id around its setup, call and teardown, and at the end writes, for every line
of ``mansoc/domain`` that ran, the node ids that ran it (``""`` for the lines run outside any
test: the modules' import — definitions, defaults, constants). A line run while a module- or
session-scoped fixture is set up goes to every test that uses the fixture, for each of them uses
what it computed. Each test's duration goes in too, so that a mutant's tests can run fastest
first.

A mutant can only change what a test does if that test executes the mutated line: before its
first execution the program is the same. So ``benchmarks/mutation.py`` runs against each mutant
only the tests that execute its line, and every test of the module when the line ran at import.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Generator, Iterable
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


# A fixture wider than a test (module, session) is set up once, inside the first test that
# asks for it, and its value is used by every later one: the lines its setup runs are counted
# under a context of its own and given to every test that uses it.
_FIXTURE = "fixture:"
_users: dict[str, set[str]] = {}
_current = ""


def _switch(context: str) -> None:
    global _current
    assert _cov is not None
    _current = context
    _cov.switch_context(context)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Generator[Any]:
    if _cov is None:
        return (yield)
    for name in getattr(item, "fixturenames", ()):
        _users.setdefault(name, set()).add(item.nodeid)
    _switch(item.nodeid)
    t0 = time.perf_counter()
    try:
        return (yield)
    finally:
        _durations[item.nodeid] = time.perf_counter() - t0
        _switch("")


@pytest.hookimpl(wrapper=True)
def pytest_fixture_setup(fixturedef: pytest.FixtureDef[Any], request: Any) -> Generator[Any]:
    if _cov is None or fixturedef.scope == "function":
        return (yield)
    outer = _current  # a fixture set up inside another's setup hands the context back
    _switch(_FIXTURE + fixturedef.argname)
    try:
        return (yield)
    finally:
        _switch(outer)


def _tests(contexts: Iterable[str]) -> list[str]:
    """The node ids behind ``contexts``: a fixture's context stands for every test using it."""
    out: set[str] = set()
    for c in contexts:
        out |= _users.get(c[len(_FIXTURE) :], set()) if c.startswith(_FIXTURE) else {c}
    return sorted(out)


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
        lines[str(path.relative_to(root))] = {str(k): _tests(v) for k, v in by_line.items()}
    Path(os.environ[ENV]).write_text(json.dumps({"lines": lines, "durations": _durations}))
    _cov = None
