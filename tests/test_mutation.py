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
    outcomes = mutation.run_mutants(chosen, workers=1, tests=TESTS)
    *_, score = mutation.score(outcomes)
    said = [
        f"{o.mutant.module}:{o.mutant.line} {o.mutant.operator}: {o.diff}"
        for o in outcomes
        if o.outcome == "survived"
    ]
    assert score >= FLOOR, said
