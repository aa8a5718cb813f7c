"""`make mutation`: mutation testing of the maths modules with Cosmic Ray.

For each module of :data:`MODULES`, ``cosmic-ray init`` enumerates its mutants (every operator
of Cosmic Ray's core set but the identity comparisons ``is``/``is not`` and bitwise operators in
place of arithmetic, which on numbers only make code that cannot run), and each mutant is
applied and tested with ``cosmic-ray mutate-and-test`` against the tests that cover that module
alone, in a copy of the repository of its own per worker (Cosmic Ray edits the file in place and
restores it). A mutant is *killed* when a test fails, the tests time out or the mutated module
cannot be imported; *survived* when every test passes. Survivors argued to be equivalent — the
program means the same — are listed in :data:`EQUIVALENT` by module, function, operator and the
mutated line, each with its argument, and count for neither side. The score is killed / (mutants
− equivalent). Results go to ``benchmarks/MUTATION.md``.

The tests run under the ``mutation`` Hypothesis profile (20 derandomised examples): a mutant
that 20 examples do not catch is reported as surviving, the conservative side.

``--sample N`` tests a fixed sample of N mutants per module (seeded: the same mutants for the
same source); the CI-sized subset in ``make test`` (``tests/test_mutation.py``) is such a sample
of ``task``, ``contact`` and ``arm`` with a floor it must keep.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import queue
import random
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent

__all__ = ["EQUIVALENT", "MODULES", "Mutant", "Outcome", "mutants", "run_mutants", "score"]

# The maths modules and the tests that cover each: the test files that import it (those whose
# runs are minutes — the shipped experiments, the meshes — left to the whole suite). A module
# the compiled kernels restate is covered by test_kernels too: its numpy definition runs there.
MODULES: dict[str, tuple[str, ...]] = {
    "task": (
        "tests/domain/test_task.py",
        "tests/domain/test_wrench_set.py",
        "tests/domain/test_kernels.py",
        "tests/domain/test_conditioning.py",
        "tests/domain/test_equilibrium.py",
    ),
    "wrench_set": ("tests/domain/test_wrench_set.py", "tests/domain/test_task.py"),
    "contact": (
        "tests/domain/test_contact.py",
        "tests/domain/test_task.py",
        "tests/domain/test_quality.py",
        "tests/domain/test_kernels.py",
    ),
    "quality": ("tests/domain/test_quality.py",),
    "finger": (
        "tests/domain/test_finger.py",
        "tests/domain/test_displacement.py",
        "tests/domain/test_workspace.py",
        "tests/domain/test_kernels.py",
    ),
    "workspace": (
        "tests/domain/test_workspace.py",
        "tests/domain/test_hand.py",
        "tests/domain/test_approach.py",
    ),
    "arm": ("tests/domain/test_arm.py", "tests/domain/test_val2.py", "tests/test_reach.py"),
    "equilibrium": ("tests/domain/test_equilibrium.py", "tests/test_actuation.py"),
    "displacement": ("tests/domain/test_displacement.py", "tests/domain/test_kernels.py"),
    "_compiled": ("tests/domain/test_kernels.py",),
}

# Survivors that mean the same program: (module, function, operator, mutated line) -> why.
EQUIVALENT: dict[tuple[str, str, str, str], str] = {
    (
        "task",
        "evaluate_task",
        "core/ReplaceComparisonOperator_Eq_Lt",
        "if reqs.shape[0] == 0:",
    ): "the early return is a shortcut: with no requirements every later path (either error)"
    " sums over none and gives error 0 with the same rank and basis, and residuals of shape"
    " (0, 6) (test_empty_requirements_give_zero_error checks both errors)",
    (
        "quality",
        "hull_facets",
        "core/ReplaceBinaryOperator_BitOr_FloorDiv",
        "def hull_facets(points: FloatArray, *, merge: bool = False) -> FloatArray | None:",
    ): "an annotation: under `from __future__ import annotations` it is a string never evaluated",
    (
        "quality",
        "ferrari_canny_epsilon",
        "core/NumberReplacer",
        "if w.ndim == 3 and w.shape[0] < 3:",
    ): "the two-contact shortcut: without it two contacts' eight edge wrenches reach the rank"
    " test, which they fail (rank <= 5: test_two_contacts_never_span_the_wrench_space), and"
    " epsilon is 0 all the same",
    (
        "wrench_set",
        "task_scale",
        "core/ReplaceComparisonOperator_NotEq_Lt",
        "if res.status != 0:",
    ): "HiGHS's statuses are 0 (optimal) to 4, never negative, and this LP is feasible"
    " (k = 0, λ = 0) and bounded (Σλ <= 1 per contact bounds every k_T): status 0 always; the"
    " check stands for a solver failure that cannot be provoked",
    (
        "_compiled",
        "warm",
        "core/NumberReplacer",
        "k.surface_distance_error(0, 0.05, site, site, 0.5, 5, 0.05, np.zeros(3), np.eye(6))",
    ): "warm() calls each kernel once so that it is compiled before a run; what the call"
    " returns is thrown away, so its arguments' values mean nothing (their types do)",
    (
        "task",
        "task_errors",
        "core/ReplaceBinaryOperator_BitAnd_Add",
        "keep = (sv > RANK_TOLERANCE * sv[:, :1]) & (sv[:, :1] > 0)",
    ): "on booleans + is or: the mutant keeps, besides the basis, the singular vectors below"
    " the rank tolerance of a system whose largest singular value is positive. Along those"
    " the wrenches project to ~1e-16 of the largest, so each adds a capability of that size"
    " and changes the error by round-off only (the batch still equals evaluate_task to 1e-12)",
}

_EXCLUDED_OPERATORS = (
    # ``is``/``is not`` on numbers: code that cannot mean anything.
    "core/ReplaceComparisonOperator_.*Is(Not)?$",
    "core/ReplaceComparisonOperator_Is",
    # Bitwise operators and ~ in place of arithmetic: on float arrays a TypeError, a kill that
    # proves nothing about the tests (the bitwise operators themselves are still mutated).
    "core/ReplaceBinaryOperator_[A-Za-z]+_(BitAnd|BitOr|BitXor|LShift|RShift)$",
    "core/ReplaceUnaryOperator_[A-Za-z]+_Invert$",
)
TIMEOUT_S = 300.0


@dataclass(frozen=True)
class Mutant:
    """One mutation as Cosmic Ray names it."""

    module: str
    operator: str
    occurrence: int
    line: int
    function: str

    @property
    def path(self) -> str:
        return f"mansoc/domain/{self.module}.py"


@dataclass(frozen=True)
class Outcome:
    mutant: Mutant
    outcome: str  # killed | survived | equivalent
    diff: str
    seconds: float


def _copy(dst: Path) -> None:
    """The repository's files (tracked and new, as they are now) into ``dst``."""
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"],
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout.split()  # fmt: skip
    for name in files:
        src = ROOT / name
        if src.is_file():
            (dst / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / name)


def _config(workdir: Path, module: str) -> Path:
    """The Cosmic Ray configuration of ``module``: what ``init`` enumerates and filters."""
    config = workdir / f"cr-{module}.toml"
    config.write_text(
        "[cosmic-ray]\n"
        f'module-path = "mansoc/domain/{module}.py"\n'
        f"timeout = {TIMEOUT_S}\n"
        "excluded-modules = []\n"
        f'test-command = "{_test_command(module)}"\n'
        "[cosmic-ray.distributor]\n"
        'name = "local"\n'
        "[cosmic-ray.filters.operators-filter]\n"
        f"exclude-operators = {json.dumps(list(_EXCLUDED_OPERATORS))}\n"
    )
    return config


def _test_command(module: str, tests: Sequence[str] | None = None) -> str:
    return (
        f"{BIN / 'python'} -m pytest -x -q -p no:cacheprovider -p no:xdist -p no:randomly "
        + " ".join(MODULES[module] if tests is None else tests)
    )


def mutants(module: str, workdir: Path) -> list[Mutant]:
    """Every mutant of ``module`` (Cosmic Ray's enumeration, filtered), in source order."""
    config = _config(workdir, module)
    db = workdir / f"{module}.sqlite"
    db.unlink(missing_ok=True)
    subprocess.run([str(BIN / "cosmic-ray"), "init", str(config), str(db)], cwd=workdir, check=True)
    subprocess.run(
        [str(BIN / "cr-filter-operators"), str(db), str(config)], cwd=workdir, check=True
    )
    dump = subprocess.run(
        [str(BIN / "cosmic-ray"), "dump", str(db)],
        cwd=workdir, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    out = []
    for line in dump.splitlines():
        item, result = json.loads(line)
        if result is not None and result.get("worker_outcome") == "skipped":
            continue
        m = item["mutations"][0]
        out.append(
            Mutant(module, m["operator_name"], int(m["occurrence"]), int(m["start_pos"][0]),
                   m.get("definition_name") or "")
        )  # fmt: skip
    # Cosmic Ray's dump comes in the order of its random job ids: the source's order instead,
    # so that a seeded sample is the same mutants for the same source.
    return sorted(out, key=lambda m: (m.line, m.operator, m.occurrence))


def _mutated_line(workdir: Path, mutant: Mutant) -> str:
    return (workdir / mutant.path).read_text().splitlines()[mutant.line - 1].strip()


def _test(workdir: Path, mutant: Mutant, tests: Sequence[str] | None = None) -> Outcome:
    t0 = time.perf_counter()
    # Bounds checks in the compiled kernels: a mutant that writes past a scratch array raises
    # instead of corrupting memory silently.
    env = {**os.environ, "HYPOTHESIS_PROFILE": "mutation", "NUMBA_BOUNDSCHECK": "1"}
    env.pop("PYTEST_XDIST_WORKER", None)
    done = subprocess.run(
        [str(BIN / "cosmic-ray"), "mutate-and-test", mutant.path, mutant.operator,
         str(mutant.occurrence), _test_command(mutant.module, tests), "--keep-stdout"],
        cwd=workdir, capture_output=True, text=True, env=env, timeout=TIMEOUT_S + 60,
    )  # fmt: skip
    result = json.loads(done.stdout.strip().splitlines()[-1])
    diff = "\n".join(
        line for line in str(result.get("diff", "")).splitlines()
        if line.startswith(("+", "-")) and not line.startswith(("+++", "---"))
    )  # fmt: skip
    test_outcome = result.get("test_outcome")
    # An exception in the worker (a mutant that breaks the module's import) is a kill.
    killed = test_outcome in ("killed", "incompetent") or result.get("worker_outcome") in (
        "exception",
        "abnormal",
    )
    outcome = "killed" if killed else "survived"
    if outcome == "survived":
        key = (mutant.module, mutant.function, mutant.operator, _mutated_line(workdir, mutant))
        if key in EQUIVALENT:
            outcome = "equivalent"
    return Outcome(mutant, outcome, diff, time.perf_counter() - t0)


def run_mutants(
    chosen: Sequence[Mutant],
    workers: int = 2,
    on_done: Callable[[Outcome], None] | None = None,
    tests: dict[str, tuple[str, ...]] | None = None,
) -> list[Outcome]:
    """Test every mutant of ``chosen``, ``workers`` at a time, each worker in a copy of the
    repository of its own; against ``tests[module]`` where given, else :data:`MODULES`'."""
    jobs: queue.Queue[Mutant] = queue.Queue()
    for m in chosen:
        jobs.put(m)
    results: list[Outcome] = []
    lock = threading.Lock()

    def work() -> None:
        with tempfile.TemporaryDirectory(prefix="mansoc-mutation-") as tmp:
            copy = Path(tmp)
            _copy(copy)
            while True:
                try:
                    mutant = jobs.get_nowait()
                except queue.Empty:
                    return
                outcome = _test(copy, mutant, None if tests is None else tests.get(mutant.module))
                with lock:
                    results.append(outcome)
                if on_done is not None:
                    on_done(outcome)

    threads = [threading.Thread(target=work) for _ in range(max(1, workers))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    order = {m: i for i, m in enumerate(chosen)}
    return sorted(results, key=lambda o: order[o.mutant])


def sample(all_mutants: Sequence[Mutant], n: int | None, seed: int = 20) -> list[Mutant]:
    """A fixed sample of ``n`` mutants (all of them when ``n`` is None or larger)."""
    if n is None or n >= len(all_mutants):
        return list(all_mutants)
    return sorted(random.Random(seed).sample(list(all_mutants), n), key=all_mutants.index)


def score(outcomes: Sequence[Outcome]) -> tuple[int, int, int, float]:
    """Killed, survived, equivalent, and the score killed / (killed + survived)."""
    killed = sum(o.outcome == "killed" for o in outcomes)
    survived = sum(o.outcome == "survived" for o in outcomes)
    equivalent = sum(o.outcome == "equivalent" for o in outcomes)
    counted = killed + survived
    return killed, survived, equivalent, (killed / counted if counted else 1.0)


def _report(per_module: dict[str, tuple[int, list[Outcome]]], n: int | None, started: str) -> str:
    lines = [
        "# Mutation testing (`make mutation`)",
        "",
        f"- date: {started} UTC; Cosmic Ray {_version()}; benchmarks/mutation.py",
        "- each mutant against the tests covering its module alone (Hypothesis profile"
        " `mutation`: 20 derandomised examples);"
        + (" every mutant" if n is None else f" a fixed sample of {n} mutants per module"),
        "- score = killed / (killed + survived); equivalent survivors, each argued in"
        " `EQUIVALENT` (benchmarks/mutation.py), count for neither",
        "",
        "| module | mutants | tested | killed | survived | equivalent | score |",
        "|---|---|---|---|---|---|---|",
    ]
    for module, (total, outcomes) in per_module.items():
        k, s, e, sc = score(outcomes)
        lines.append(
            f"| {module} | {total} | {len(outcomes)} | {k} | {s} | {e} | {100 * sc:.1f} % |"
        )
    lines += ["", "## Survivors", ""]
    for module, (_, outcomes) in per_module.items():
        for o in outcomes:
            if o.outcome != "survived":
                continue
            m = o.mutant
            change = o.diff.replace("\n", " → ").replace("|", "\\|")
            lines.append(f"- `{module}.py:{m.line}` ({m.function}, {m.operator}): `{change}`")
    return "\n".join(lines) + "\n"


def _version() -> str:
    from importlib.metadata import version

    return version("cosmic-ray")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/mutation.py", description=__doc__)
    p.add_argument("--modules", nargs="*", default=list(MODULES), choices=list(MODULES))
    p.add_argument("--sample", type=int, help="a fixed sample of N mutants per module")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "MUTATION.md")
    args = p.parse_args(argv)
    started = f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M}"
    per_module: dict[str, tuple[int, list[Outcome]]] = {}
    with tempfile.TemporaryDirectory(prefix="mansoc-mutation-init-") as tmp:
        _copy(Path(tmp))
        enumerated = {m: mutants(m, Path(tmp)) for m in args.modules}
    for module in args.modules:
        everything = enumerated[module]
        chosen = sample(everything, args.sample)
        print(f"{module}: {len(chosen)} of {len(everything)} mutants", flush=True)

        def said(o: Outcome) -> None:
            print(f"  {o.outcome:<10} {o.mutant.line:>4} {o.mutant.operator} ({o.seconds:.0f} s)",
                  flush=True)  # fmt: skip

        per_module[module] = (len(everything), run_mutants(chosen, args.workers, said))
        args.out.write_text(_report(per_module, args.sample, started))
    for module, (_, outcomes) in per_module.items():
        k, s, e, sc = score(outcomes)
        print(f"{module}: {k} killed, {s} survived, {e} equivalent: {100 * sc:.1f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
