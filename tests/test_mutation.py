"""The CI-sized subset of `make mutation` (benchmarks/mutation.py): a fixed sample of mutants
of the task error, the contact model and the arm, each against its module's own tests, must
keep a floor of kills. The full run, over every maths module, is `make mutation`."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from benchmarks import mutation

pytestmark = pytest.mark.slow

SAMPLE = 2  # mutants per module
FLOOR = 0.8  # the share of the sample's non-equivalent mutants that must be killed
# The modules' own test files: the sample's mutants are in reach of them.
TESTS = {
    "task": ("tests/domain/test_task.py",),
    "contact": ("tests/domain/test_contact.py", "tests/domain/test_quality.py"),
    "arm": ("tests/domain/test_arm.py",),
}


def test_a_fixed_sample_of_mutants_is_killed() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        mutation._copy(Path(tmp))
        chosen = [
            m
            for module in TESTS
            for m in mutation.sample(mutation.mutants(module, Path(tmp)), SAMPLE)
        ]
    assert len(chosen) == SAMPLE * len(TESTS)
    # The files as they are, no coverage pass: Coverage.py's run of test_arm alone would take
    # longer than the sample does.
    outcomes = mutation.run_mutants(chosen, workers=1, tests=TESTS, select=False)
    *_, score = mutation.score(outcomes)
    said = [
        f"{o.mutant.module}:{o.mutant.line} {o.mutant.operator}: {o.diff}"
        for o in outcomes
        if o.outcome == "survived"
    ]
    assert score >= FLOOR, said


# The driver's own parts, at unit level.

_SOURCE = """from __future__ import annotations


def f(x: int | None, /, y: float = 1.0, *, z: bool = False) -> int | None:
    w: float | None = (
        y * 2
    )
    if x is None:
        return None
    return x * 3
"""


def _mutant(operator: str, line: int, col: int, end_col: int) -> mutation.Mutant:
    return mutation.Mutant("m", operator, 1, line, "f", col, line, end_col)


@pytest.mark.parametrize(
    ("operator", "line", "col", "end_col", "why"),
    [
        ("core/ReplaceBinaryOperator_BitOr_Add", 4, 13, 14, mutation.ANNOTATION),  # x: int | None
        ("core/ReplaceBinaryOperator_BitOr_Add", 4, 67, 68, mutation.ANNOTATION),  # -> ... | None
        ("core/ReplaceBinaryOperator_BitOr_Add", 5, 13, 14, mutation.ANNOTATION),  # w: ... | None
        ("core/ReplaceBinaryOperator_Mul_Div", 4, 40, 41, mutation.KEYWORD_MARKER),  # the `*`
        ("core/ReplaceBinaryOperator_Mul_Div", 6, 10, 11, None),  # y * 2
        ("core/ReplaceBinaryOperator_Mul_Div", 10, 13, 14, None),  # x * 3
        ("core/NumberReplacer", 4, 35, 38, None),  # the default 1.0
    ],
)
def test_static_equivalence_knows_annotations_and_the_keyword_marker(
    operator: str, line: int, col: int, end_col: int, why: str | None
) -> None:
    lines = _SOURCE.splitlines()
    assert lines[line - 1][col:end_col] in ("|", "*", "1.0"), (lines[line - 1], col)
    assert mutation.static_equivalence(_mutant(operator, line, col, end_col), _SOURCE) == why


def test_annotations_count_only_where_they_are_never_evaluated() -> None:
    eager = _SOURCE.replace("from __future__ import annotations\n", "#\n")
    m = _mutant("core/ReplaceBinaryOperator_BitOr_Add", 4, 13, 14)
    assert mutation.static_equivalence(m, eager) is None


def test_statement_spans_are_the_innermost_statement() -> None:
    spans = mutation.statement_spans(_SOURCE)
    assert spans[4] == range(4, 5)  # the def's header, not its body
    assert spans[5] == spans[6] == spans[7] == range(5, 8)  # a statement over three lines
    assert spans[8] == range(8, 9)  # the if's header
    assert spans[9] == range(9, 10)
    assert 3 not in spans  # a blank line


def test_tests_for_a_line_fastest_first_and_all_of_them_at_import() -> None:
    cov = mutation.LineCoverage(
        {1: frozenset({""}), 5: frozenset({"b", "a"}), 6: frozenset({"c"})},
        {"a": 2.0, "b": 1.0, "c": 0.5, "d": 0.1},
    )
    assert cov.tests_for(range(5, 6)) == ("b", "a")
    assert cov.tests_for(range(5, 7)) == ("c", "b", "a")
    assert cov.tests_for(range(7, 8)) == ()
    assert cov.tests_for(range(1, 2)) == ("d", "c", "b", "a")
    assert cov.tests_for(None) == ("d", "c", "b", "a")


def test_a_run_in_part_is_a_uniform_sample_with_wilsons_interval() -> None:
    todo = [mutation.Mutant("arm", "core/NumberReplacer", i, i, "f") for i in range(200)]
    order = mutation.shuffled(todo, "arm")
    assert order == mutation.shuffled(todo, "arm")  # the same order on every resume
    assert sorted(order, key=todo.index) == todo
    assert order != todo
    assert mutation.shuffled(todo, "finger") != order
    # Wilson's interval: 90 of 100 killed is 82.6–94.5 %; nothing tested says nothing.
    assert mutation.interval(90, 10) == pytest.approx((0.82563, 0.94477), abs=1e-5)
    assert mutation.interval(10, 0) == pytest.approx((0.72246, 1.0), abs=1e-5)
    assert mutation.interval(0, 0) == (0.0, 1.0)


def test_equivalent_survivors_are_classified_from_the_table() -> None:
    (key, why), *_ = mutation.EQUIVALENT.items()
    module, function, mutated = key
    assert mutated is not None
    m = mutation.Mutant(module, "core/NumberReplacer", 1, 1, function)
    diff = f"-    original\n+    {mutated}"
    survived = mutation.Outcome(m, "survived", diff, 0.0, 3)
    assert mutation.classify(survived).outcome == "equivalent"
    assert mutation.classify(survived).why == why
    killed = mutation.Outcome(m, "killed", diff, 0.0, 3)
    assert mutation.classify(killed).outcome == "killed"
    other = mutation.Outcome(m, "survived", diff + " + 1", 0.0, 3)
    assert mutation.classify(other).outcome == "survived"
    # A removed line is keyed "del <line>"; a function's None entry takes its every mutant.
    removal = mutation.Mutant("contact", "core/RemoveDecorator", 0, 50, "ContactModel")
    gone = mutation.Outcome(removal, "survived", "-\n-    @property", 0.0, 67)
    assert mutation.classify(gone).outcome == "equivalent"
    warm = mutation.Mutant("_compiled", "core/NumberReplacer", 0, 1, "warm")
    assert mutation.classify(mutation.Outcome(warm, "survived", "-a\n+b", 0.0)).outcome == (
        "equivalent"
    )


def test_a_shared_fixtures_lines_go_to_every_test_that_uses_it(tmp_path: Path) -> None:
    """The coverage plugin, run for real: a line run only while a session fixture is set up
    (inside the first test that asks for it) belongs to each test using the fixture; a line a
    test runs itself, to that test alone."""
    import json
    import os
    import subprocess
    import sys

    root = Path(__file__).resolve().parent.parent
    (tmp_path / "test_shared.py").write_text(
        "import pytest\n"
        "from mansoc.domain import geometry\n\n"
        "@pytest.fixture(scope='session')\n"
        "def vector():\n"
        "    return geometry.as_vector([1, 2, 3])\n\n"
        "def test_first(vector):\n"
        "    assert vector[0] == 1\n\n"
        "def test_second(vector):\n"
        "    assert vector[2] == 3\n\n"
        "def test_alone():\n"
        "    with pytest.raises(ValueError):\n"
        "        geometry.as_vector([1, 2])\n"
    )
    out = tmp_path / "coverage.json"
    env = {**os.environ, "MANSOC_MUTATION_COVERAGE": str(out)}
    subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p",
         "benchmarks.mutation_coverage", "--rootdir", str(tmp_path), str(tmp_path)],
        cwd=root, env=env, check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    lines = json.loads(out.read_text())["lines"]["mansoc/domain/geometry.py"]
    source = (root / "mansoc/domain/geometry.py").read_text().splitlines()
    first = next(i for i, text in enumerate(source, 1) if "def as_vector" in text)
    setflags = next(i for i in range(first, first + 10) if "setflags" in source[i - 1])
    raises = next(i for i in range(first, first + 10) if "raise ValueError" in source[i - 1])
    used = lines[str(setflags)]
    assert any(t.endswith("::test_first") for t in used)
    assert any(t.endswith("::test_second") for t in used)
    assert not any(t.endswith("::test_alone") for t in used)
    assert [t.rsplit("::", 1)[1] for t in lines[str(raises)]] == ["test_alone"]


def test_the_kernels_scalar_code_is_tested_with_the_jit_off() -> None:
    """The arm's reach loop is compiled by the kernels: its lines (and the fast-path decorator
    naming its binding) are tested with numba's JIT off, the rest of the arm on the numpy path;
    ``_compiled`` with the JIT off but for a decorator removed (with the JIT on and the
    kernels in use, where the removal shows); another module as the caller's environment had
    it but for those two switches."""
    source = (mutation.ROOT / "mansoc/domain/arm.py").read_text()
    lines = source.splitlines()
    jit = mutation.jit_lines("arm", source)

    def line_of(text: str) -> int:
        return next(i for i, line in enumerate(lines, 1) if text in line)

    for inside in (
        "def reach_margins_loop(",
        "first = lo + ((q[jt] - lo) % turn)",
        "s += r03[kk, i] * rot[f, kk, j]",
        "@kernels.fast_path(_margins_compiled)",
        "return _bindings.reach_margins(",
    ):
        assert line_of(inside) in jit, inside
    for outside in ("def fk(", "first = lo + np.mod(q - lo, turn)", "def margins("):
        assert line_of(outside) not in jit, outside
    assert mutation.jit_lines("task", source) == frozenset()
    kernels_source = (mutation.ROOT / "mansoc/domain/_compiled.py").read_text()
    every = range(1, len(kernels_source.splitlines()) + 1)
    assert set(every) <= mutation.jit_lines("_compiled", kernels_source)
    os_env = {"NUMBA_DISABLE_JIT": "1", "MANSOC_KERNELS": "numpy"}
    with pytest.MonkeyPatch.context() as mp:
        for k, v in os_env.items():
            mp.setenv(k, v)
        plain = mutation._env("task")
        part = mutation._env("arm", jit_off=True)
        rest = mutation._env("arm")
        kernels = mutation._env("_compiled", jit_off=True)
        compiled = mutation._env("_compiled")
    assert "NUMBA_DISABLE_JIT" not in plain
    assert "MANSOC_KERNELS" not in plain
    assert part["NUMBA_DISABLE_JIT"] == "1"
    assert "MANSOC_KERNELS" not in part
    assert rest["MANSOC_KERNELS"] == "numpy"
    assert "NUMBA_DISABLE_JIT" not in rest
    assert kernels["NUMBA_DISABLE_JIT"] == "1"
    assert "NUMBA_DISABLE_JIT" not in compiled
    assert "MANSOC_KERNELS" not in compiled
    assert all(e["MANSOC_TEST_ORDER"] == "given" for e in (plain, part, rest, kernels))
    removed = mutation.Mutant("_compiled", "core/RemoveDecorator", 0, 59, "")
    assert mutation.compiles(removed)
    assert not mutation.compiles(mutation.Mutant("_compiled", "core/NumberReplacer", 0, 59, ""))
    assert not mutation.compiles(mutation.Mutant("arm", "core/RemoveDecorator", 0, 59, ""))


def test_a_mutants_tests_run_in_the_order_given() -> None:
    """The suite puts its slow tests first; under the driver's environment the order given
    (fastest first) stands, so a mutant stops at its fastest failing test."""
    from tests import conftest

    class Item:
        def __init__(self, name: str, slow: bool) -> None:
            self.name, self.slow = name, slow

        def get_closest_marker(self, name: str) -> object | None:
            return object() if name == "slow" and self.slow else None

    given = [Item("fast", False), Item("slow", True), Item("quick", False)]
    items = list(given)
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("MANSOC_TEST_ORDER", raising=False)
        conftest.pytest_collection_modifyitems(items)  # type: ignore[arg-type]
        assert [i.name for i in items] == ["slow", "fast", "quick"]
        items = list(given)
        mp.setenv("MANSOC_TEST_ORDER", mutation._env("task")["MANSOC_TEST_ORDER"])
        conftest.pytest_collection_modifyitems(items)  # type: ignore[arg-type]
        assert [i.name for i in items] == ["fast", "slow", "quick"]


def test_coverage_sees_the_reach_loop_only_with_the_jit_off(tmp_path: Path) -> None:
    """Coverage.py, run for real on one test: the scalar reach loop's lines are executed with
    the JIT off, and invisible on the numpy path (where the kernels never run)."""
    mutation._copy(tmp_path)
    test = "tests/domain/test_arm.py::test_reach_margins_are_the_best_branchs_wrapped_margin"
    source = (tmp_path / "mansoc/domain/arm.py").read_text()
    loop = next(
        i
        for i, line in enumerate(source.splitlines(), 1)
        if "first = lo + ((q[jt] - lo) % turn)" in line
    )
    span = range(loop, loop + 1)
    off = mutation.line_coverage("arm", tmp_path, [test], jit_off=True)
    assert len(off.tests_for(span)) == 1  # the compiled-path parameter of that test
    numpy_path = mutation.line_coverage("arm", tmp_path, [test])
    assert numpy_path.tests_for(span) == ()


def test_the_fork_server_runs_pytest_as_a_fresh_process_would(tmp_path: Path) -> None:
    """The server, run for real on a small suite: a pass and a failure told apart, the
    request's environment and directory in force (its own copy of a module imported, not
    another on the path), a hanging run killed at its timeout, and the server still serving."""
    import os
    import time

    copy, elsewhere = tmp_path / "copy", tmp_path / "server"
    (copy / "tests").mkdir(parents=True)
    elsewhere.mkdir()
    (copy / "probe.py").write_text("WHERE = 'copy'\n")
    (elsewhere / "probe.py").write_text("WHERE = 'server'\n")  # first on the server's path
    (copy / "tests" / "test_probe.py").write_text(
        "import os, time\n"
        "import probe\n"
        "def test_env():\n"
        "    assert os.environ['PROBE'] == '1' and probe.WHERE == 'copy'\n"
        "def test_fails():\n"
        "    assert False\n"
        "def test_hangs():\n"
        "    time.sleep(60)\n"
    )
    env = {"PATH": "/usr/bin:/bin", "PROBE": "1"}
    server = mutation._ForkServer(
        cwd=elsewhere, env={**os.environ, "PYTHONPATH": str(mutation.ROOT)}, timeout=2.0
    )

    def failed(test: str, env: dict[str, str]) -> bool:
        return server.failed([f"tests/test_probe.py::{test}"], copy, env)

    try:
        assert not failed("test_env", env)
        assert failed("test_env", {"PATH": "/usr/bin:/bin", "PROBE": "0"})
        assert failed("test_fails", env)
        t0 = time.monotonic()
        assert failed("test_hangs", env)  # killed at the 2 s timeout
        assert time.monotonic() - t0 < 30.0
        assert not failed("test_env", env)  # still serving
    finally:
        assert server.close() == 0


def test_the_store_keeps_every_outcome_written_whole(tmp_path: Path) -> None:
    """Outcomes appended to a gzip store come back; one cut short by a kill is dropped, and a
    store reopened is rewritten as one stream with the same records."""
    assert mutation._open_store("task", 3, tmp_path, fresh=True, root=mutation.ROOT) == {}
    for k in range(2):
        m = mutation.Mutant("task", "core/NumberReplacer", k, 10 + k, "f")
        mutation._append(mutation.Outcome(m, "killed", "-a\n+b", 0.5, 2, "", "then"), tmp_path)
    path = tmp_path / "task.jsonl.gz"
    total, stored = mutation.load("task", tmp_path)
    assert (total, sorted(stored)) == (3, ["core/NumberReplacer#0", "core/NumberReplacer#1"])
    path.write_bytes(path.read_bytes()[:-40])  # into the last record's compressed line
    assert sorted(mutation.load("task", tmp_path)[1]) == ["core/NumberReplacer#0"]
    kept = mutation._open_store("task", 3, tmp_path, fresh=False, root=mutation.ROOT)
    assert sorted(kept) == ["core/NumberReplacer#0"]
    assert sorted(mutation.load("task", tmp_path)[1]) == ["core/NumberReplacer#0"]
