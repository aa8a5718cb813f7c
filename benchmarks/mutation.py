"""`make mutation`: mutation testing of the maths modules with Cosmic Ray.

For each module of :data:`MODULES`, ``cosmic-ray init`` enumerates its mutants (every operator
of Cosmic Ray's core set but the identity comparisons ``is``/``is not`` and bitwise operators in
place of arithmetic, which on numbers only make code that cannot run). The module's covering
tests run once under Coverage.py (``benchmarks/mutation_coverage.py``), which tells which test
executes which line. Then each mutant is made with Cosmic Ray's operator, written into a copy
of the repository of its worker's own and tested there against the tests that execute its
statement, fastest first and stopping at the first failure (every covering test when the
statement runs at import), and the file put back. A test that never executes the mutated line
cannot see the mutant: up to that line the program is the same.

A mutant is *killed* when a test fails, the tests time out or the mutated module cannot be
imported; *survived* when every test passes (*uncovered* when no test executes it). Equivalent
mutants — the program means the same — count for neither side: those of two classes recognised
from the syntax tree (:func:`static_equivalence`: an annotation, the keyword-only marker made
positional-only), and survivors named one by one under their arguments (:data:`EQUIVALENT`).
The score is killed / (killed + survived).

Each outcome is appended as it comes to ``benchmarks/mutation/<module>.jsonl.gz`` under the digest
of the module's source: a whole run takes hours, and ``make mutation`` resumes where the last
one stopped; a change to the module starts it afresh, and ``--survivors`` tests the survivors
again after tests were added. The mutants run in a seeded random order, so that a module run in
part (``_compiled`` has thousands) has tested a uniform sample, reported with Wilson's interval.
``benchmarks/MUTATION.md`` is written from those files.

Code that numba compiles is tested as Python: Coverage.py cannot see compiled code, and a
mutant would make numba compile every kernel its tests call again (its disk cache watches the
sources). ``_compiled``'s mutants, and those of the functions of another module that the kernels
compile (:data:`JIT_PARTS`: the arm's scalar reach loop), run with numba's JIT off, the kernels
still in use (the same source, the same branches; a mutant that only numba's typing would refuse
survives instead, the conservative side); the rest of such a module runs on the numpy path
(``MANSOC_KERNELS=numpy``), which never loads the kernels.

The tests run under the ``mutation`` Hypothesis profile (20 derandomised examples): a mutant
that 20 examples do not catch is reported as surviving, the conservative side.

``--sample N`` tests a fixed sample of N mutants per module (seeded: the same mutants for the
same source) and only prints its score; the CI-sized subset in ``make test``
(``tests/test_mutation.py``) is such a sample of ``task``, ``contact`` and ``arm`` with a floor
it must keep.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import datetime
import difflib
import functools
import gzip
import hashlib
import json
import math
import os
import queue
import random
import re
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

__all__ = [
    "EQUIVALENT",
    "JIT_PARTS",
    "MODULES",
    "LineCoverage",
    "Mutant",
    "Outcome",
    "classify",
    "compiles",
    "line_coverage",
    "load",
    "mutants",
    "report",
    "run_mutants",
    "sample",
    "score",
    "statement_spans",
    "static_equivalence",
]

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

JIT_PARTS: dict[str, tuple[tuple[str, ...], tuple[str, ...]] | None] = {
    "_compiled": None,
    "arm": (
        ("_margins_compiled", "reach_margins_loop", "_wrist_rotation", "_joint_margin"),
        ("tests/domain/test_arm.py",),
    ),
}
"""For a module the kernels compile from: the functions they compile (with any decorator naming
one) and the tests that run them with the JIT off; None for the kernels' own module, every line
of it, tested by its own tests."""

# Survivors that mean the same program: each argument, with the mutants it covers as (module,
# function, the line as the mutant has it, "del <line>" for one it removes); a line of None
# stands for every mutant of that function.
_ARGUED: tuple[tuple[str, tuple[tuple[str, str, str | None], ...]], ...] = (
    (
        "an array's size is never negative: <= 0 is == 0",
        (
            ("task", "evaluate_task", "if w.size <= 0:"),
            ("task", "task_errors", "if w.size <= 0:"),
            ("task", "capability", "if w.size <= 0:"),
            ("wrench_set", "task_scale", "if reqs.shape[0] <= 0:"),
            ("wrench_set", "task_scale", "if n <= 0:"),
            ("wrench_set", "_kkt_step", "if support.size <= 0:"),
            ("workspace", "_best_solutions", "if sel.size <= 0:"),
            ("_compiled", "task_evaluation_well_set", "if sv.shape[0] <= 0 or not sv[0] > 0:"),
        ),
    ),
    (
        (
            "numpy's reshape infers the length given as any negative number, not -1 alone (numpy"
            " 2.4): reshape(-2, n) is reshape(-1, n)"
        ),
        (
            ("task", "task_errors", "mat = np.moveaxis(w, 2, 1).reshape(b, 6, - 2)"),
            ("workspace", "_best_on_branch", "flat = index.reshape(r.size, - 2)"),
            (
                "arm",
                "_margins_compiled",
                "rot = np.asarray(rotations, dtype=float).reshape(- 2, 3, 3)",
            ),
            ("arm", "_margins_compiled", "org = np.asarray(origins, dtype=float).reshape(- 2, 3)"),
            ("arm", "reach_margins", "rot = np.asarray(rotations, dtype=float).reshape(- 2, 3, 3)"),
            ("arm", "reach_margins", "org = np.asarray(origins, dtype=float).reshape(- 2, 3)"),
            (
                "arm",
                "reach_margins",
                "r03 = self._rotation03(q1.ravel(), q2.ravel(), q3.ravel()).reshape(- 2, 4, 3, 3)",
            ),
            ("arm", "margins", "rot = np.asarray(rotations, dtype=float).reshape(- 2, 3, 3)"),
            ("arm", "margins", "org = np.asarray(origins, dtype=float).reshape(- 2, 3)"),
            (
                "workspace",
                "index_at",
                "return np.asarray(self._interp(p.reshape(- 2, 3))[:, 0].reshape(p.shape[:-1]))",
            ),
            (
                "workspace",
                "gradient_at",
                "return np.asarray(self._interp(p.reshape(- 2, 3))[:, 1:].reshape(p.shape))",
            ),
            ("workspace", "seeds", "p = np.asarray(points, dtype=float).reshape(- 2, 3)"),
            ("workspace", "solve_arrays", "p = np.asarray(points, dtype=float).reshape(- 2, 3)"),
            (
                "workspace",
                "build_workspace",
                'centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(- 2, 3)',
            ),
            (
                "workspace",
                "_grid_bounds",
                "theta = np.concatenate([theta, corners.reshape(4, - 2).T])",
            ),
            (
                "workspace",
                "_weighted",
                "np.broadcast_to(theta0.reshape(- 2, *([1] * (flex.ndim - 2)), 1),"
                " (*flex.shape[:-1], 1)),",
            ),
            (
                "displacement",
                "_follow_compiled",
                "np.asarray(thetas, dtype=float).reshape(- 2, 4),",
            ),
            (
                "displacement",
                "_follow_compiled",
                "np.asarray(targets, dtype=float).reshape(- 2, 3),",
            ),
            (
                "displacement",
                "follow_contacts",
                "th = np.asarray(thetas, dtype=float).reshape(- 2, 4)",
            ),
            (
                "displacement",
                "follow_contacts",
                "goal = np.asarray(targets, dtype=float).reshape(- 2, 3)",
            ),
            (
                "finger",
                "refine_many",
                "goal = np.asarray(targets, dtype=float).reshape(- 2, 3)",
            ),
            (
                "finger",
                "refine_many",
                "theta = self.clip(np.asarray(seeds, dtype=float).reshape(- 2, 4))",
            ),
            (
                "wrench_set",
                "_closest_compiled",
                "reqs = np.asarray(requirements, dtype=float).reshape(- 2, 6)",
            ),
            (
                "wrench_set",
                "_closest_compiled",
                "return Closest(reqs, d2, points, weights.reshape(- 2, k, m))",
            ),
            (
                "wrench_set",
                "closest_points",
                "reqs = np.asarray(requirements, dtype=float).reshape(- 2, 6)",
            ),
            (
                "wrench_set",
                "closest_points",
                "return Closest(reqs, d2, points, weights.reshape(- 2, k, m))",
            ),
            (
                "wrench_set",
                "closest_points_qp",
                "reqs = np.asarray(requirements, dtype=float).reshape(- 2, 6)",
            ),
            (
                "wrench_set",
                "closest_points_qp",
                "return Closest(reqs, d2, points, weights.reshape(- 2, k, m))",
            ),
            (
                "wrench_set",
                "task_scale",
                "reqs = np.asarray(requirements, dtype=float).reshape(- 2, 6)",
            ),
            ("task", "_requirement_rows", "out = np.array(rows, dtype=float).reshape(- 2, 6)"),
            (
                "contact",
                "wrench_matrix",
                "return np.asarray(np.moveaxis(w, 0, 1).reshape(6, - 2), dtype=float)",
            ),
            (
                "quality",
                "ferrari_canny_epsilon",
                "points = np.moveaxis(w, -2, -1).reshape(- 2, 6) if w.ndim == 3 else w.T",
            ),
        ),
    ),
    (
        "the product's last axis has length 1 (a column): index -1 is index 0",
        (
            ("displacement", "_rates", "rates = (pinv @ velocity[..., None])[..., -1]"),
            (
                "displacement",
                "_rates",
                "rates = rates + climb - (pinv @ (j @ climb[..., None]))[..., -1]",
            ),
        ),
    ),
    (
        (
            "a cache of a pure function of the (frozen) finger: its size, or its absence, changes"
            " how often the kernels' arrays are built, never what they hold"
        ),
        (
            ("displacement", "", "@functools.lru_cache(maxsize= 17)"),
            ("displacement", "", "@functools.lru_cache(maxsize= 15)"),
            ("displacement", "", "del @functools.lru_cache(maxsize=16)"),
        ),
    ),
    (
        (
            "without its fast path the numpy definition runs, which computes what the kernel does"
            " (test_kernels holds the two equal)"
        ),
        (
            ("displacement", "", "del @kernels.fast_path(_follow_compiled)"),
            ("wrench_set", "", "del @kernels.fast_path(_closest_compiled)"),
            ("arm", "", "del @kernels.fast_path(_margins_compiled)"),
            ("arm", "Puma560", "del @kernels.fast_path(_margins_compiled)"),
        ),
    ),
    (
        "a batch of one row (one finger, one contact): index -1 is index 0",
        (
            ("displacement", "follow_contact", "r = float(residual[ -1])"),
            ("displacement", "follow_contact", "return IKResult(joints[ -1], r, r < 1e-6)"),
            (
                "equilibrium",
                "cone_violation",
                "return float(cone_violations(as_vector(force)[None], as_vector(normal)[None],"
                " friction)[ -1])",
            ),
            (
                "arm",
                "ik_all",
                "r03 = self._rotation03(np.array([q1]), np.array([q2]), np.array([q3]))[ -1]",
            ),
            (
                "arm",
                "reaches",
                "return bool(self.reachable(hand_frame.rotation[None],"
                " hand_frame.translation[None])[ -1])",
            ),
            (
                "arm",
                "margin_of",
                "return float(self.margins(hand_frame.rotation[None],"
                " hand_frame.translation[None])[ -1])",
            ),
        ),
    ),
    (
        (
            "min 2t has the same optimal set as min t, and the result reports t itself (x[-1]), not"
            " the objective's value"
        ),
        (("equilibrium", "build", "cost[-1] = 2.0"),),
    ),
    (
        "linprog's statuses are 0 (optimal) to 4, never negative: > 0 is != 0",
        (
            (
                "equilibrium",
                "equilibrium_forces",
                "return lp.result(None if res.status > 0 or res.x is None else np.asarray(res.x))",
            ),
        ),
    ),
    (
        (
            "intensities are non-negative and every column of a pyramid pushes (normal part 1): a"
            " contact's normal force is never below 0, so a minimum of -1 binds no more than 0 does"
        ),
        (
            (
                "equilibrium",
                "build",
                "cls, wrenches: ArrayLike, forces: ArrayLike, normals: ArrayLike,"
                " min_normal: float = -1.0",
            ),
            ("equilibrium", "equilibrium_forces", "min_normal: float = -1.0,"),
        ),
    ),
    (
        (
            "HiGHS sizes the constraint matrix from the LP's own num_row_ and num_col_ when the"
            " model is passed: the matrix's num_row_ is never read"
        ),
        (
            ("equilibrium", "__init__", "lp.a_matrix_.num_row_ = a.shape[ 1]"),
            ("equilibrium", "__init__", "lp.a_matrix_.num_row_ = a.shape[ -1]"),
        ),
    ),
    (
        (
            'a task\'s error is checked to be "distance" or "paper" when it is made, and'
            ' "paper" > "distance": <= is =='
        ),
        (("task", "distance", 'return self.error <= "distance"'),),
    ),
    (
        "robustness thresholds are checked to be non-negative when a task is made: != 0 is > 0",
        (
            ("task", "_requirement_rows", "if omega != 0:"),
            ("task", "requirement_labels", "if omega != 0:"),
        ),
    ),
    (
        (
            "a task's robustness is checked to be 6 numbers when it is made, as many as AXIS_NAMES:"
            " zip never has a shorter side to be strict about"
        ),
        (
            (
                "task",
                "requirement_labels",
                "for name, omega in zip(AXIS_NAMES, self.robustness, strict=False):",
            ),
        ),
    ),
    (
        (
            "the loop from column 0 takes the maximum of column 0 with itself first: the same"
            " maximum"
        ),
        (("task", "column_max", "for j in range( 0, x.shape[-1]):"),),
    ),
    (
        (
            "HiGHS's statuses are 0 (optimal) to 4, never negative, and this LP is feasible (k = 0,"
            " λ = 0) and bounded (Σλ <= 1 per contact bounds every k_T): status 0 always; the check"
            " stands for a solver failure that cannot be provoked"
        ),
        (("wrench_set", "task_scale", "if res.status < 0:"),),
    ),
    (
        (
            "a Protocol's members only declare what a contact model has: each model defines its own"
            " properties, and a runtime check of the protocol (isinstance) asks only that the"
            " attribute exists"
        ),
        (("contact", "ContactModel", "del @property"),),
    ),
    (
        (
            "wrenches come as a (6, N) matrix or (k, 6, m) per contact: ndim is 2 or 3, where <= 2"
            " is == 2"
        ),
        (("contact", "wrench_matrix", "if w.ndim <= 2:"),),
    ),
    (
        (
            "singular values are never negative, so the initial value changes the maximum only of"
            " no singular value at all, where the mask is empty either way"
        ),
        (("contact", "wrench_basis", "keep = s > RANK_TOLERANCE * s.max(initial= -1.0)"),),
    ),
    (
        (
            "the two-contact shortcut taken never (or for one contact only): two contacts' edge"
            " wrenches then reach the rank test, which they fail (rank <= 5:"
            " test_two_contacts_never_span_the_wrench_space), and epsilon is 0 all the same"
        ),
        (
            ("quality", "ferrari_canny_epsilon", "if not w.ndim == 3 and w.shape[0] < 3:"),
            ("quality", "ferrari_canny_epsilon", "if w.ndim > 3 and w.shape[0] < 3:"),
            ("quality", "ferrari_canny_epsilon", "if w.ndim < 3 and w.shape[0] < 3:"),
            ("quality", "ferrari_canny_epsilon", "if w.ndim != 3 and w.shape[0] < 3:"),
            ("quality", "ferrari_canny_epsilon", "if w.ndim == 2 and w.shape[0] < 3:"),
            ("quality", "ferrari_canny_epsilon", "if w.ndim == 4 and w.shape[0] < 3:"),
            ("quality", "ferrari_canny_epsilon", "if w.ndim == 3 and w.shape[0] < 2:"),
            ("quality", "ferrari_canny_epsilon", "if w.ndim == 3 and w.shape[ 1] < 3:"),
        ),
    ),
    (
        "edge wrenches come as (k, 6, m) or (6, N): ndim is 2 or 3, where >= 3 is == 3",
        (
            ("quality", "ferrari_canny_epsilon", "if w.ndim >= 3 and w.shape[0] < 3:"),
            (
                "quality",
                "ferrari_canny_epsilon",
                "points = np.moveaxis(w, -2, -1).reshape(-1, 6) if w.ndim >= 3 else w.T",
            ),
        ),
    ),
    (
        "for (6, N) columns shape[0] is 6, never < 3: the shortcut is taken exactly as before",
        (("quality", "ferrari_canny_epsilon", "if w.ndim <= 3 and w.shape[0] < 3:"),),
    ),
    (
        (
            "for a 2-D (6, N) moveaxis(w, -2, -1) is w.T, (N, 6), and reshape(-1, 6) keeps it: both"
            " branches give the same points"
        ),
        (
            (
                "quality",
                "ferrari_canny_epsilon",
                "points = np.moveaxis(w, -2, -1).reshape(-1, 6) if w.ndim <= 3 else w.T",
            ),
        ),
    ),
    (
        (
            "six points span at most a 5-D simplex, with no 6-D interior: Qhull cannot build their"
            " hull and epsilon is 0 all the same (test_six_points_never_have_an_interior)"
        ),
        (
            (
                "quality",
                "ferrari_canny_epsilon",
                "if points.shape[0] < 6 or np.linalg.matrix_rank(points, tol=1e-9) < 6:",
            ),
        ),
    ),
    (
        "the rank of an (N, 6) matrix is at most 6: != 6 is < 6",
        (
            (
                "quality",
                "ferrari_canny_epsilon",
                "if points.shape[0] < 7 or np.linalg.matrix_rank(points, tol=1e-9) != 6:",
            ),
        ),
    ),
    (
        (
            "np.minimum(s, 1.0) already maps every s >= 1 to cos(pi) = -1.0 exactly, a weight of"
            " 0: the where's condition chooses between two zeros there, and a cap of 2 changes"
            " nothing, for the condition sends every s above 1 to the 0 branch"
        ),
        tuple(
            (
                "finger",
                "joint_limit_weight",
                f"return np.where({cond}, (np.cos(np.pi * np.minimum(s, {cap})) + 1.0) / 2.0, 0.0)",
            )
            for cond, cap in (
                ("s <= 2.0", "1.0"),
                ("s <= 1.0", "2.0"),
                ("s < 1.0", "1.0"),
                ("s != 1.0", "1.0"),
            )
        ),
    ),
    (
        (
            "on two boolean arrays a * b and a // b (numpy's floor division by False gives 0) are"
            " 1 exactly where both are True, as a & b: np.all sees the same truth values"
        ),
        (
            (
                "finger",
                "within_limits",
                "np.all((th >= self.joint_min - tol) * (th <= self.joint_max + tol), axis=-1)",
            ),
            (
                "finger",
                "within_limits",
                "np.all((th >= self.joint_min - tol) // (th <= self.joint_max + tol), axis=-1)",
            ),
            ("wrench_set", "_most_improving", "used = (own == j) * (lam > 0)"),
            (
                "workspace",
                "_planar_candidates",
                "ok = feasible[..., None] * np.all((flex >= lo) & (flex <= hi), axis=-1)",
            ),
            (
                "workspace",
                "_best_solutions",
                "ok = (theta0 >= finger.joint_min[0]) * (theta0 <= finger.joint_max[0])",
            ),
            ("workspace", "seeds", "valid = np.all((idx >= 0) // (idx < shape), axis=-1)"),
            ("workspace", "seeds", "valid = np.all((idx >= 0) * (idx < shape), axis=-1)"),
            ("workspace", "solve_arrays", "reachable = ok // (residual <= tol) & (index > 0)"),
            ("workspace", "solve_arrays", "reachable = ok & (residual <= tol) // (index > 0)"),
            ("workspace", "solve_arrays", "reachable = ok * (residual <= tol) & (index > 0)"),
            ("workspace", "solve_arrays", "reachable = ok & (residual <= tol) * (index > 0)"),
            (
                "workspace",
                "_planar_candidates",
                "ok = feasible[..., None] & np.all((flex >= lo) * (flex <= hi), axis=-1)",
            ),
        ),
    ),
    (
        (
            "build_workspace only skips bins beyond the chain's stretch from the first flexion"
            " axis on both abduction branches: radial ≥ 0, so the second branch's distance"
            " hypot(radial + a0, z) is never below the first's hypot(|radial − a0|, z) and the"
            " min is the first; a change to the second leaves the min or lowers it, and a"
            " threshold compared with != admits every bin but one at exactly stretch + bin —"
            " more bins searched, each beyond the stretch found unreachable, the same model"
        ),
        (
            *(
                ("workspace", "build_workspace", f"np.hypot({term}, centres[:, {axis}]),")
                for term, axis in (
                    ("radial + finger.abduction_offset", 1),
                    ("radial / finger.abduction_offset", 2),
                    ("radial // finger.abduction_offset", 2),
                    ("radial % finger.abduction_offset", 2),
                    ("radial * finger.abduction_offset", 2),
                    ("radial ** finger.abduction_offset", 2),
                    ("radial - finger.abduction_offset", 2),
                )
            ),
            (
                "workspace",
                "build_workspace",
                "todo = np.flatnonzero(near != float(finger.links.sum()) + bin_size)",
            ),
            (
                "workspace",
                "build_workspace",
                "todo = np.flatnonzero(near < float(finger.links.sum()) + bin_size)",
            ),
        ),
    ),
    (
        (
            "the seed's key is the rounded distance (steps of 1e-3 bins) times 1e4 less the"
            " index over _max_index, a tie-break within [0, 1]: any _max_index at or above the"
            " largest index keeps it there (an empty model has no valid bin, every key inf),"
            " and any factor above 1e3 keeps distinct rounded distances more than 1 apart"
        ),
        (
            ("workspace", "_max_index", "return max(float(self.index.max()), 1.0)"),
            ("workspace", "_max_index", "return max(float(self.index.max()), -1.0)"),
            (
                "workspace",
                "seeds",
                "key = np.round(dist / self.bin_size, 3) * 10001.0 - values / self._max_index",
            ),
            (
                "workspace",
                "seeds",
                "key = np.round(dist / self.bin_size, 3) * 9999.0 - values / self._max_index",
            ),
        ),
    ),
    (
        (
            "a clipped index only reads the value of a bin already marked invalid (off the"
            " grid): -1 reads the last bin instead of the first, and its key is set to inf"
            " either way"
        ),
        (("workspace", "seeds", "idx = np.clip(idx, -1, shape - 1)"),),
    ),
    (
        "the floor of a floor division is the floor of the division",
        (
            ("workspace", "_grid_bounds", "lo = np.floor(pts.min(axis=0) // bin_size) - 1"),
            (
                "arm",
                "_nearest_branch",
                "fits = range(math.ceil((lo - q[i]) / turn), math.floor((hi - q[i]) // turn) + 1)",
            ),
        ),
    ),
    (
        (
            "R36 is a rotation: r36[2, 2] is within ±1 up to round-off, and cb enters only a sign"
            " test and atan2(sb, cb), which depends on the ratio alone — a clip bound of ±2"
            " instead of ±1 changes an angle by round-off at most"
        ),
        (
            ("arm", "_wrist_solutions", "cb = float(np.clip(r36[2, 2], - 2.0, 1.0))"),
            ("arm", "_wrist_solutions", "cb = float(np.clip(r36[2, 2], -1.0, 2.0))"),
            ("arm", "reach_margins", "cb = np.clip(r36[..., 2, 2], - 2.0, 1.0)"),
            ("arm", "reach_margins", "cb = np.clip(r36[..., 2, 2], -1.0, 2.0)"),
            ("arm", "reach_margins_loop", "cb = min( 2.0, max(-1.0, r36[2, 2]))"),
            ("arm", "reach_margins_loop", "cb = min(1.0, max( -2.0, r36[2, 2]))"),
            ("arm", "reach_margins_loop", "cb = min(1.0, max(- 2.0, r36[2, 2]))"),
        ),
    ),
    (
        (
            "in the singular branch sb < 1e-9 and R36 is a rotation, so |cb| is 1 to round-off"
            " and never 0: cb >= 0 is cb > 0; and Ry(π) is Ry(−π), so q5 = +π, and q6 shifted"
            " by 2π (− π for + π), are the same posture, which the 2π wrap to the reference"
            " makes the same joints"
        ),
        (
            ("arm", "_wrist_solutions", "q5 = 0.0 if cb >= 0 else -math.pi"),
            ("arm", "_wrist_solutions", "q5 = 0.0 if cb > 0 else math.pi"),
            ("arm", "_wrist_solutions", "q5 = 0.0 if cb > 0 else +math.pi"),
            ("arm", "_wrist_solutions", "q6 = total - q4 if cb >= 0 else q4 - total + math.pi"),
            ("arm", "_wrist_solutions", "q6 = total - q4 if cb > 0 else q4 - total - math.pi"),
        ),
    ),
    (
        (
            "the second shoulder angle φ − π − off is φ + π − off less a turn, which the 2π wrap"
            " to the reference takes away; and both shoulder angles give u = ±ρ cos(off), the"
            " same u², the same cos ψ: when one is out of the elbow's reach so is the other, and"
            " a break there skips only a solution that does not exist"
        ),
        (
            ("arm", "ik_all", "for q1 in (phi + off, phi - math.pi - off):"),
            ("arm", "ik_all", "break"),
            (
                "arm",
                "reach_margins_loop",
                "q[0] = phi + off if branch < 4 else phi - math.pi - off",
            ),
            ("arm", "reach_margins_loop", "break"),
            (
                "arm",
                "reach_margins",
                "q1 = np.stack([phi + off, phi + off, phi - math.pi - off, phi + math.pi - off],"
                " axis=1)",
            ),
            (
                "arm",
                "reach_margins",
                "q1 = np.stack([phi + off, phi + off, phi + math.pi - off, phi - math.pi - off],"
                " axis=1)",
            ),
        ),
    ),
    (
        (
            "a tolerance's own edge: < and <= (> and >=) differ only when the value is exactly"
            " the bound, a slack for round-off where either side is a right answer (sb = 1e-9:"
            " either wrist formula reaches the pose to 1e-9; ρ = |d3| − 1e-12 or |cos ψ| ="
            " 1 + 1e-12: the clipped solution misses by less than the 1e-6 of solve's check)"
        ),
        (
            ("arm", "_wrist_solutions", "if sb <= 1e-9:"),
            ("arm", "ik_all", "if rho <= abs(d3) - 1e-12:"),
            ("arm", "ik_all", "if abs(cpsi) >= 1 + 1e-12:"),
            ("arm", "reach_margins_loop", "if rho > abs(d3) - 1e-12:"),
            ("arm", "reach_margins_loop", "if abs(cpsi) >= 1 + 1e-12:"),
            (
                "arm",
                "reach_margins",
                "ok = (np.abs(cpsi) < 1 + 1e-12) & (rho >= abs(d3) - 1e-12)[:, None]",
            ),
            (
                "arm",
                "reach_margins",
                "ok = (np.abs(cpsi) <= 1 + 1e-12) & (rho > abs(d3) - 1e-12)[:, None]",
            ),
        ),
    ),
    (
        (
            "on booleans a // b and a * b are a & b (1 // 1 = 1, 0 // 1 = 0, numpy's x // 0 = 0,"
            " with a warning; a * b is the product of 0s and 1s), and np.where reads each as the"
            " same condition"
        ),
        (
            (
                "arm",
                "reach_margins",
                "ok = (np.abs(cpsi) <= 1 + 1e-12) // (rho >= abs(d3) - 1e-12)[:, None]",
            ),
            (
                "arm",
                "reach_margins",
                "ok = (np.abs(cpsi) <= 1 + 1e-12) * (rho >= abs(d3) - 1e-12)[:, None]",
            ),
        ),
    ),
    (
        (
            "the scalar reach loop's eight branches are every (shoulder, elbow, wrist sign)"
            " combination; a test turned round gives the same eight in another order, and the"
            " maximum over them does not depend on the order; branch % 2 is 0 or 1, so <= 0 is"
            " == 0; and a ninth branch (8) is the fifth again (the second shoulder, elbow +,"
            " sign +), which cannot raise the maximum"
        ),
        (
            ("arm", "reach_margins_loop", "sign = 1.0 if branch % 2 <= 0 else -1.0"),
            ("arm", "reach_margins_loop", "elbow = 1.0 if (branch // 2) % 2 <= 0 else -1.0"),
            ("arm", "reach_margins_loop", "for branch in range( 9):"),
            (
                "arm",
                "reach_margins_loop",
                "q[0] = phi + off if not branch < 4 else phi + math.pi - off",
            ),
            (
                "arm",
                "reach_margins_loop",
                "q[0] = phi + off if branch >= 4 else phi + math.pi - off",
            ),
            ("arm", "reach_margins_loop", "elbow = 1.0 if (branch // 2) % 2 == 1 else -1.0"),
            ("arm", "reach_margins_loop", "elbow = 1.0 if (branch // 2) % 2 != 0 else -1.0"),
            ("arm", "reach_margins_loop", "elbow = 1.0 if (branch // 2) % 2 > 0 else -1.0"),
            ("arm", "reach_margins_loop", "sign = 1.0 if branch % 2 > 0 else -1.0"),
            ("arm", "reach_margins_loop", "sign = 1.0 if branch % 2 != 0 else -1.0"),
            ("arm", "reach_margins_loop", "sign = 1.0 if branch % 2 == 1 else -1.0"),
            ("arm", "reach_margins_loop", "sign = 1.0 if not branch % 2 == 0 else -1.0"),
            (
                "arm",
                "reach_margins_loop",
                "elbow = 1.0 if not (branch // 2) % 2 == 0 else -1.0",
            ),
            # (branch // 2) % 3 == 0 for branch // 2 in {0, 3}: elbow + on branches 0, 1, 6, 7,
            # still both elbows on each shoulder
            ("arm", "reach_margins_loop", "elbow = 1.0 if (branch // 2) % 3 == 0 else -1.0"),
        ),
    ),
    (
        (
            "the wrapped margin where a shift is out of range: where first > hi, best is"
            " replaced by the gap outside in the result, whatever it held (−inf or +inf), and at"
            " first = hi both give 0 (the scalar loop's first >= hi); where"
            " second > hi (or second = hi, margin 0), its negative or zero margin cannot raise"
            " best, which is ≥ 0 wherever first fits"
        ),
        (
            (
                "arm",
                "_wrapped_margin",
                "best = np.where(first <= hi, np.minimum(first - lo, hi - first), np.inf)",
            ),
            (
                "arm",
                "_wrapped_margin",
                "best = np.where(second != hi, np.maximum(best, np.minimum(second - lo, hi -"
                " second)), best)",
            ),
            (
                "arm",
                "_wrapped_margin",
                "best = np.where(second < hi, np.maximum(best, np.minimum(second - lo, hi -"
                " second)), best)",
            ),
            ("arm", "_joint_margin", "if second < hi:"),
            ("arm", "_joint_margin", "if second != hi:"),
            ("arm", "_wrapped_margin", "return np.asarray(np.where(first < hi, best, outside))"),
            *(
                (
                    "arm",
                    "_wrapped_margin",
                    f"best = np.where(first <= hi, np.minimum(first - lo, hi - first), {v})",
                )
                for v in ("+np.inf", "not np.inf")
            ),
            ("arm", "_joint_margin", "if first >= hi:"),
        ),
    ),
    (
        (
            "_wrist_rotation's step[2, 0] is 0 from np.zeros and written only as 0: writing that"
            " 0 to step[2, 1] or step[2, 2] (-1) instead, which sa or ca overwrites in the same"
            " assignment, changes nothing"
        ),
        (
            ("arm", "_wrist_rotation", "step[2, -1], step[2, 1], step[2, 2] = 0.0, sa, ca"),
            ("arm", "_wrist_rotation", "step[2, 1], step[2, 1], step[2, 2] = 0.0, sa, ca"),
            ("arm", "_wrist_rotation", "step[2, 2], step[2, 1], step[2, 2] = 0.0, sa, ca"),
        ),
    ),
    (
        (
            "singular values, the raised-cosine weight cubed times a square root and ρ ="
            " hypot(px, py) are never negative: != 0 is > 0"
        ),
        (
            ("arm", "ik_all", "if rho != 0:"),
            ("arm", "reach_margins_loop", "ratio = d3 / rho if rho != 0 else 0.0"),
            (
                "arm",
                "reach_margins",
                "off = np.arcsin(np.clip(d3 / np.where(rho != 0, rho, np.inf), -1.0, 1.0))",
            ),
            ("_compiled", "task_evaluation_well_set", "if sv.shape[0] == 0 or not sv[0] != 0:"),
            ("_compiled", "_rank", "if not sv[0] != 0:"),
            ("_compiled", "error_gradient", "if sv.shape[0] == 0 or not sv[0] != 0:"),
            ("_compiled", "reach_rows", "if not (res <= tol and value != 0):"),
        ),
    ),
    (
        (
            "each caller of _cholesky falls back, when it refuses a pivot, to a decomposition"
            " that computes the same (np.linalg.solve in _spd_solve; in _radii the eigen-"
            " decomposition, the same radii wherever no eigenvalue is under its 1e-16 floor),"
            " and hands it only matrices positive definite beyond round-off (J Jᵀ + 1e-10 I;"
            " J Jᵀ with λ_min ≥ 4 det / tr² > 1e-12 tr²/4): a pivot refused changes the path,"
            " not the answer, and a negative one never comes (!= 0 is > 0)"
        ),
        tuple(
            ("_compiled", "_cholesky", f"if not d{i} {op} 0:")
            for i in range(3)
            for op in ("<=", "!=")
        ),
    ),
    (
        (
            "_radii's guard only chooses between the Cholesky of J Jᵀ and the floored eigen-"
            " decomposition, which agree wherever λ_min ≥ 1e-16; a mutated trace or test sends"
            " a matrix to the other one, where the Cholesky refuses any it cannot factor and"
            " changes only radii below 1e-8 (λ_min < 1e-16) by less than 1e-8"
        ),
        (
            ("_compiled", "_radii", "tr = jj[0, 0] + jj[1, 1] // jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] % jj[1, 1] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] ** jj[1, 1] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] - jj[1, 1] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] + jj[1, 1] - jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] + jj[1, 1] % jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] + jj[1, 1] ** jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] // jj[1, 1] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[ 1, 0] + jj[1, 1] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[ -1, 0] + jj[1, 1] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 1] + jj[1, 1] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, -1] + jj[1, 1] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] + jj[ 2, 1] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] + jj[ 0, 1] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] + jj[1, 2] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] + jj[1, 0] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] + jj[1, 1] + jj[ 1, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] + jj[1, 1] + jj[2, 1]"),
            ("_compiled", "_radii", "tr = jj[0, 0] / jj[1, 1] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] + jj[1, 1] / jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] * jj[1, 1] + jj[2, 2]"),
            ("_compiled", "_radii", "tr = jj[0, 0] + jj[1, 1] * jj[2, 2]"),
            (
                "_compiled",
                "_radii",
                "if not tr > 0 and 4.0 * _det3(jj) / (tr * tr) > 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > 1 and 4.0 * _det3(jj) / (tr * tr) > 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > -1 and 4.0 * _det3(jj) / (tr * tr) > 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > 0 and 5.0 * _det3(jj) / (tr * tr) > 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > 0 and 3.0 * _det3(jj) / (tr * tr) > 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > 0 and 4.0 * _det3(jj) / (tr * tr) > 1.000000000001"
                " and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > 0 and 4.0 * _det3(jj) * (tr * tr) > 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > 0 and 4.0 * _det3(jj) - (tr * tr) > 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > 0 and 4.0 * _det3(jj) / (tr / tr) > 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > 0 and 4.0 * _det3(jj) / (tr // tr) > 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > 0 and 4.0 % _det3(jj) / (tr * tr) > 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > 0 and 4.0 * _det3(jj) / (tr ** tr) > 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr == 0 and 4.0 * _det3(jj) / (tr * tr) > 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > 0 and 4.0 * _det3(jj) / (tr * tr) == 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr > 0 and 4.0 * _det3(jj) / (tr * tr) >= 1e-12 and _cholesky(jj, low):",
            ),
            (
                "_compiled",
                "_radii",
                "if tr < 0 and 4.0 * _det3(jj) / (tr * tr) > 1e-12 and _cholesky(jj, low):",
            ),
            *(
                (
                    "_compiled",
                    "_radii",
                    f"if {guard} and _cholesky(jj, low):",
                )
                for guard in (
                    "tr > 0 and 4.0 * _det3(jj) // (tr * tr) > 1e-12",
                    "tr > 0 and 4.0 * _det3(jj) % (tr * tr) > 1e-12",
                    "tr > 0 and 4.0 + _det3(jj) / (tr * tr) > 1e-12",
                    "tr > 0 and 4.0 * _det3(jj) / (tr + tr) > 1e-12",
                    "tr <= 0 and 4.0 * _det3(jj) / (tr * tr) > 1e-12",
                    "tr >= 0 and 4.0 * _det3(jj) / (tr * tr) > 1e-12",
                    "tr != 0 and 4.0 * _det3(jj) / (tr * tr) > 1e-12",
                )
            ),
        ),
    ),
    (
        (
            "when no bin near the point is reachable the caller reads only bi (bi < 0: no seed);"
            " bj's and bk's starting values are never read"
        ),
        (
            ("_compiled", "_seed_bin", "best, bi, bj, bk = np.inf, -1, +1, -1"),
            ("_compiled", "_seed_bin", "best, bi, bj, bk = np.inf, -1, -1, +1"),
            ("_compiled", "_seed_bin", "best, bi, bj, bk = np.inf, -1,  1, -1"),
            ("_compiled", "_seed_bin", "best, bi, bj, bk = np.inf, -1, -1,  1"),
        ),
    ),
    (
        "with no requirement the gradient's sums over requirements are empty: it is the zeros"
        " it starts as, returned early or not",
        (("_compiled", "error_gradient", "if k == 0 or nreq < 0 or free.shape[0] == 0:"),),
    ),
    (
        (
            "the paper's gradient: along a basis vector b whose capability is at least |T·b| the"
            " magnitude is |T·b|, so the residual has no part along b (resid·b = T·b − sgn·|T·b|"
            " = 0) and the magnitude's derivative, whichever branch computes it, is multiplied"
            " by 0: taking the capability's branch also at cap ≥ |T·b| changes nothing"
        ),
        (
            ("_compiled", "error_gradient", "if cap[t, b] != abs(proj[t, b]):"),
            ("_compiled", "error_gradient", "if cap[t, b] <= abs(proj[t, b]):"),
            ("_compiled", "error_gradient", "acc = 1.0"),
            ("_compiled", "error_gradient", "acc = -1.0"),
            ("_compiled", "error_gradient", "for i in range( 5):"),
            ("_compiled", "error_gradient", "for i in []:"),
            ("_compiled", "error_gradient", "acc += requirements[t, i] + db[i, b]"),
            ("_compiled", "error_gradient", "acc += requirements[t, i] - db[i, b]"),
        ),
    ),
    (
        (
            "a scratch array one longer than its use: every read and write indexes its first"
            " entries (_newton's 3-vectors in _tip_jac, _forward and _spd_solve, whose LU"
            " fallback never runs on J Jᵀ + 1e-10 I; m_ through _product_into(u, m_, db), whose"
            " sums run over u's six columns; shifted through _index's four joints; the scalar"
            " reach loop's q through six joints, its matrices through their 3 × 3 block)"
        ),
        (
            ("_compiled", "_newton_scratch", "np.empty( 4),"),
            ("_compiled", "_basis_derivative", "m_ = np.empty(( 7, r))"),
            ("_compiled", "follow_contacts", "shifted = np.empty( 5)"),
            ("arm", "reach_margins_loop", "q = np.zeros( 7)"),
            *(
                ("arm", "reach_margins_loop", f"{name} = np.zeros(({shape}))")
                for name in ("r36", "r03", "step", "tmp")
                for shape in (" 4, 3", "3, 4")
            ),
        ),
    ),
    (
        (
            "σ_max ≤ 0 only for W = 0 (no contact can push), where the kernel hands the error to"
            " the numpy definition (NaN); going on instead, it computes that same Σ_T |T|² (rank"
            " 0: nothing is met)"
        ),
        (("_compiled", "task_evaluation_well_set", "if sv.shape[0] == 0 or not sv[0] > -1:"),),
    ),
    (
        (
            "no Puma560 or ArmBound is ever compared, hashed or assigned to (their fields hold"
            " numpy arrays: eq=False keeps identity semantics), so the methods eq=True generates"
            " are never called, and frozen forbids only what never happens"
        ),
        (
            ("arm", "", "@dataclass(frozen=False, eq=False)"),
            ("arm", "", "@dataclass(frozen=True, eq=True)"),
            ("arm", "Puma560", "@dataclass(frozen=True, eq=True)"),
            ("arm", "ArmBound", "@dataclass(frozen=True, eq=True)"),
        ),
    ),
    (
        (
            "a one-dimensional array's shape[-1] is its shape[0] (_rotation03's joint angles,"
            " distance_gradient's free contacts)"
        ),
        (
            (
                "arm",
                "_rotation03",
                "out = np.broadcast_to(np.eye(3), (q1.shape[ -1], 3, 3)).copy()",
            ),
            ("arm", "_rotation03", "step = np.zeros((q.shape[ -1], 3, 3))"),
            ("_compiled", "distance_gradient", "for f in range(free.shape[ -1]):"),
        ),
    ),
    (
        (
            "the closest point's weights are a convex combination, never negative: a weight"
            " skipped at <= 0 is one skipped at == 0, and one never skipped (< 0, == -1) adds 0·s"
        ),
        (
            ("_compiled", "distance_gradient", "if lam <= 0.0:"),
            ("_compiled", "distance_gradient", "if lam == -1.0:"),
            ("_compiled", "distance_gradient", "if lam < 0.0:"),
        ),
    ),
    (
        (
            "the wrist reads R36's first three columns only (entries [0..2, 0..2]): a fourth"
            " column, the target's position carried along, is never looked at"
        ),
        (("arm", "ik_all", "r36 = r03.T @ tt[:3, : 4]"),),
    ),
    (
        (
            "every solution ik_all returns reaches the pose to round-off, or within its 1e-12"
            " slacks to well under 1e-6 (test_all_solutions_reach_the_pose, the IK's"
            " completeness and boundary tests): solve's check never rejects one, with atol 1e-6"
            " as with 1 + 1e-6 (with −1 + 1e-6 it rejects all, and is caught)"
        ),
        (
            (
                "arm",
                "solve",
                "sols = [q for q in self.ik_all(tt, ref, margin) if np.allclose(self.fk(q), tt,"
                " atol= 1.000001)]",
            ),
        ),
    ),
    (
        "seeds() and solve_many() of one point answer one row: its index -1 is 0",
        (
            ("workspace", "seed", "return joints[ -1] if ok[0] else None"),
            ("workspace", "seed", "return joints[0] if ok[ -1] else None"),
            (
                "workspace",
                "solve",
                "return self.solve_many(finger, as_vector(point)[None, :], tol=tol)[ -1]",
            ),
        ),
    ),
    (
        (
            "a bin's joints stay NaN until a posture of positive index replaces them (better is"
            " index > best, from 0), so where its index is 0 either choice of the where is NaN;"
            " and the index is never negative"
        ),
        tuple(
            ("workspace", "build_workspace", f"joints[sel] = np.where(ix[:, None] {c}, j, np.nan)")
            for c in ("> -1", ">= 0", "!= 0")
        ),
    ),
    (
        (
            "the weighted index is a product of non-negative factors (the joint-limit weight"
            " cubed, singular values), as is every stored one: != 0 is > 0"
        ),
        (
            ("workspace", "reachable_fraction", "return float(np.mean(self.index != 0))"),
            ("workspace", "seeds", "valid &= values != 0"),
            ("workspace", "solve_arrays", "reachable = ok & (residual <= tol) & (index != 0)"),
        ),
    ),
    (
        "the joint bounds are both of length 4 (the finger model checks them): zip's strict checks"
        " nothing more",
        (
            (
                "workspace",
                "_grid_bounds",
                "corners = np.array(np.meshgrid(*zip(finger.joint_min, finger.joint_max,"
                " strict=False)))",
            ),
        ),
    ),
    (
        (
            "the flexion joints are always (P, K, E, 3) — targets, samples, elbows, joints — so"
            " flex.ndim is 4, and 4 // 2 is 4 − 2"
        ),
        (
            (
                "workspace",
                "_weighted",
                "np.broadcast_to(theta0.reshape(-1, *([1] * (flex.ndim // 2)), 1),"
                " (*flex.shape[:-1], 1)),",
            ),
        ),
    ),
    (
        (
            "the golden-section probe solves one angle per target (phi[:, None]): the samples'"
            " axis has length 1, so its index -1 is 0"
        ),
        (
            ("workspace", "at", "return jj[rows, -1, e], ix[rows, 0, e]"),
            ("workspace", "at", "return jj[rows, 0, e], ix[rows, -1, e]"),
        ),
    ),
    (
        (
            "the distal link's angle enters only through its cosine and sine and the 2π-wrapped"
            " joints: a grid shifted by 2π, or run backwards from −π (−π − kδ is −π + (n − k)δ"
            " less 2π), is the same n angles, to round-off"
        ),
        tuple(
            ("workspace", "_best_on_branch", f"grid = {start} step * np.arange(samples)")
            for start in ("np.pi +", "+np.pi +", "-np.pi -")
        ),
    ),
    (
        (
            "the Newton loop's break taken once the residual is within tol: a continue in its place"
            " skips every later step as well, for nothing changes the residual in between"
        ),
        (("finger", "refine", "continue"), ("finger", "refine_many", "continue")),
    ),
    (
        "the solve's right-hand side is (..., 3, 1): its last column is its only one, [..., -1] is"
        " [..., 0]",
        (
            (
                "finger",
                "refine_many",
                "th = self.clip(th + (jt @ np.linalg.solve(j @ jt + damping, e[..., None]))"
                "[..., -1])",
            ),
        ),
    ),
    (
        (
            "a row lower bound of 0 (not inf is False) is Σ λ >= 0, which λ >= 0 implies: the QP"
            " is the same"
        ),
        (
            (
                "wrench_set",
                "closest_points_qp",
                "lp.row_lower_ = np.full(k, not highspy.kHighsInf)",
            ),
            (
                "wrench_set",
                "_solve_in_x",
                "lp.row_lower_ = np.concatenate([target, np.full(k, not highspy.kHighsInf)])",
            ),
        ),
    ),
    (
        (
            "with no columns (n = k m is never negative) the LP's W λ = k_T T/|T| leaves every"
            " k_T at 0: the shortcut not taken gives the 0 it would"
        ),
        (("wrench_set", "task_scale", "if n == -1:"), ("wrench_set", "task_scale", "if n < 0:")),
    ),
    (
        "norms are never negative: > 0 is != 0",
        (
            ("wrench_set", "task_scale", "reqs, norms = reqs[norms != 0], norms[norms > 0]"),
            ("wrench_set", "task_scale", "reqs, norms = reqs[norms > 0], norms[norms != 0]"),
        ),
    ),
    (
        "the k_T are independent (each has weights of its own): max 2 Σ k_T has the maximisers"
        " of max Σ k_T",
        (("wrench_set", "task_scale", "cost[:n_req] = - 2.0"),),
    ),
    (
        "scipy's linprog reports a status of 0 to 4, never a negative one: > 0 is != 0",
        (("wrench_set", "task_scale", "if res.status > 0:"),),
    ),
    (
        (
            "HiGHS reads num_col_ (num_row_, Hessian dim_) entries of each array it is given:"
            " a longer array's tail is never read, and a Hessian of x alone padded or cut in its"
            " λ columns (which have none) is the same Hessian"
        ),
        (
            ("wrench_set", "_solve_in_x", "a = np.zeros(( 7 + k, 6 + n))"),
            ("wrench_set", "_solve_in_x", "lp.col_cost_ = np.zeros( 7 + n)"),
            ("wrench_set", "_solve_in_x", "lp.col_upper_ = np.full( 7 + n, highspy.kHighsInf)"),
            ("wrench_set", "_solve_in_x", "hess.dim_ = 5 + n"),
            ("wrench_set", "_solve_in_x", "hess.index_ = np.arange( 7, dtype=np.int32)"),
            ("wrench_set", "_solve_in_x", "hess.value_ = np.full( 7, 2.0)"),
        ),
    ),
    (
        "min c |x|² over the same constraints has the same minimiser for every c > 0",
        (
            ("wrench_set", "_solve_in_x", "hess.value_ = np.full(6, 3.0)"),
            ("wrench_set", "_solve_in_x", "hess.value_ = np.full(6, 1.0)"),
        ),
    ),
    (
        (
            "the polish's weights are never negative (the caller clips HiGHS's point at 0, and"
            " every step clips at 0): lam != 0 is lam > 0"
        ),
        (
            (
                "wrench_set",
                "_polish",
                "lam = _kkt_step(w_kept, own, k, target, lam, np.flatnonzero(lam != 0))",
            ),
            ("wrench_set", "_polish", "support = np.flatnonzero(lam != 0)"),
            ("wrench_set", "_most_improving", "used = (own == j) & (lam != 0)"),
            ("wrench_set", "_most_improving", "reduced[lam != 0] = 0.0"),
        ),
    ),
    (
        (
            "the polish breaks when a step changes nothing: a continue instead repeats that step"
            " from the same lam, which changes nothing again, to the end of the loop"
        ),
        (("wrench_set", "_polish", "continue"),),
    ),
    (
        (
            "a used column is never the one chosen for any reduced cost that is not below the"
            " (negative) threshold: 1 does as well as 0"
        ),
        (("wrench_set", "_most_improving", "reduced[lam > 0] = 1.0"),),
    ),
    (
        (
            "a contact not held is below its budget by more than 1e-7: 1 − Σ λ is positive and"
            " the max never takes its other argument"
        ),
        (
            (
                "wrench_set",
                "_kkt_step",
                "reach = min(reach, float(max( -1.0, 1.0 - sums[jj]) / grow[jj]))",
            ),
        ),
    ),
    (
        (
            "the step is cut where its first weight reaches 0, so lam + reach · step is at least"
            " −1 ulp, which the next line zeroes: clipping at −1 leaves nothing it would not"
        ),
        (("wrench_set", "_kkt_step", "out = np.maximum(lam + reach * step, -1.0)"),),
    ),
    (
        (
            "the step ends on the segment from lam towards the least-squares point of a convex"
            " objective, never above lam's value; where the two are equal, either is the same"
            " closest point"
        ),
        (
            (
                "wrench_set",
                "_kkt_step",
                "return out if _objective(w_kept, target, out) != _objective(w_kept, target, lam)"
                " else lam",
            ),
            (
                "wrench_set",
                "_kkt_step",
                "return out if _objective(w_kept, target, out) <= _objective(w_kept, target, lam)"
                " else lam",
            ),
        ),
    ),
    (
        (
            "the inner where only keeps the division finite where the outer one discards it (a"
            " requirement within MET): another non-zero fill there, or d itself at d = MET,"
            " gives the same terms (a fill of 0 divides by zero, which a test refuses)"
        ),
        tuple(
            (
                "wrench_set",
                "distance_gradient",
                f"res = res * np.where(d > MET, 1.0 / (2.0 * np.where({inner})), 0.0)[:, None]",
            )
            for inner in ("d > MET, d, 2.0", "d >= MET, d, 1.0")
        ),
    ),
    (
        (
            "the workspace's bins are solved each on its own (every operation of _best_solutions"
            " is per target, the arg-max per row): the chunk's length only sets how many go into"
            " one vectorised call, and how often progress is reported; any positive length builds"
            " the same model, bit for bit"
        ),
        (("workspace", "", "_CHUNK = 1025"), ("workspace", "", "_CHUNK = 1023")),
    ),
    (
        (
            "a − π and a + π differ by 2π, which the modulo takes away: the same angle in"
            " [−π, π), to round-off"
        ),
        (
            (
                "workspace",
                "_wrap",
                "return np.asarray((a - np.pi) % (2 * np.pi) - np.pi, dtype=float)",
            ),
        ),
    ),
    (
        "dividing by ±1 is multiplying by it",
        (
            (
                "workspace",
                "_planar_candidates",
                "q2 = np.arccos(np.clip(cos_q2, -1.0, 1.0))[..., None] / np.array([1.0, -1.0])",
            ),
        ),
    ),
    (
        (
            "warm() calls each kernel once so that it is compiled before a run and throws the"
            " results away: a mutant that still runs changes when a kernel compiles, never what it"
            " computes (one that breaks a call fails the import: a kill)"
        ),
        (("_compiled", "warm", None),),
    ),
    (
        ("numba's on-disk cache decides when a kernel is compiled, never what it computes"),
        (("_compiled", "", '_jit = numba.njit(cache=False, error_model="numpy")'),),
    ),
    (
        (
            "a kernel that only the bindings call, from Python (no compiled kernel calls it),"
            " runs as Python without its decorator, calling the same compiled helpers in the same"
            " order on the same doubles: the same results, later (tested with the JIT on, where a"
            " helper's removal fails to compile)"
        ),
        (("_compiled", "", "del @_jit"),),
    ),
    (
        (
            "_cholesky is handed only matrices positive definite beyond round-off (J Jᵀ + 1e-10"
            " I; J Jᵀ with λ_min > 1e-12 tr²/4): no pivot is ever ≤ 0, so a test widened to let"
            " one through (>= 0, > -1) is never met; _spd_solve's test inverted sends each matrix"
            " to np.linalg.solve, the same solution to round-off, which Newton's steps absorb"
            " within the tolerance they stop at"
        ),
        (
            ("_compiled", "_cholesky", "if not d0 > -1:"),
            ("_compiled", "_cholesky", "if not d0 >= 0:"),
            ("_compiled", "_cholesky", "if not d1 >= 0:"),
            ("_compiled", "_cholesky", "if not d1 > -1:"),
            ("_compiled", "_cholesky", "if not d2 > -1:"),
            ("_compiled", "_cholesky", "if not d2 >= 0:"),
            ("_compiled", "_spd_solve", "if not not _cholesky(a, low):"),
            ("_compiled", "_spd_solve", "if  _cholesky(a, low):"),
        ),
    ),
    (
        (
            "a scratch array larger than its use (one more row, column or entry): every read and"
            " write indexes within the size it had (the Newton steps' 3-vectors and 3 × 3 and 3 ×"
            " 4 blocks, the radii's, the index climb's, the site frames' twelve rows of three, the"
            " six-entry wrenches and residuals, the capabilities' six-entry subgradients); the LU"
            " fallback that would read a whole (3, 4) J Jᵀ never runs (its pivots are positive);"
            " _task_error's norms hold the first requirement's |E(T)|², which it discards"
        ),
        (
            ("_compiled", "_newton_scratch", "np.empty((3, 5)),"),
            ("_compiled", "_newton_scratch", "np.empty(( 4, 4)),"),
            ("_compiled", "_newton_scratch", "np.empty((3, 4)),"),
            ("_compiled", "_newton_scratch", "np.empty(( 4, 3)),"),
            ("_compiled", "_newton_scratch", "np.zeros((3, 4)),"),
            ("_compiled", "_newton_scratch", "np.zeros(( 4, 3)),"),
            ("_compiled", "reach_rows", "local = np.empty((5, 4))"),
            ("_compiled", "reach_rows", "local = np.empty(( 6, 3))"),
            ("_compiled", "compliance_errors", "tip = np.empty( 4)"),
            ("_compiled", "compliance_errors", "jac = np.empty(( 4, 4))"),
            ("_compiled", "compliance_errors", "jac = np.empty((3, 5))"),
            ("_compiled", "_radii", "low = np.zeros(( 4, 3))"),
            ("_compiled", "_radii", "low = np.zeros((3, 4))"),
            ("_compiled", "_radii", "g = np.empty( 4)"),
            ("_compiled", "_radii", "z = np.empty( 4)"),
            (
                "_compiled",
                "_task_error",
                "return _error_in_basis(u, sv, w_mat, k, m, requirements,"
                " rank_tolerance, np.empty( 1))",
            ),
            ("_compiled", "_error_in_basis", "res = np.empty( 7)"),
            ("_compiled", "error_gradient", "resid = np.empty((nreq, 7))"),
            ("_compiled", "_kept_basis", "keep = np.zeros( 7, dtype=np.bool_)"),
            ("_compiled", "_capabilities", "subgrad = np.zeros((nreq, r, 7))"),
            ("_compiled", "_basis_derivative", "dg = np.empty(( 7, 6))"),
            ("_compiled", "follow_contacts", "rates = np.empty( 5)"),
            ("_compiled", "follow_contacts", "grad = np.empty( 5)"),
            ("_compiled", "follow_contacts", "s_tip = np.empty( 4)"),
            ("_compiled", "follow_contacts", "s_jac = np.empty(( 4, 4))"),
            ("_compiled", "follow_contacts", "s_jac = np.empty((3, 5))"),
            ("_compiled", "follow_contacts", "s_a = np.empty((3, 4))"),
            ("_compiled", "follow_contacts", "s_a = np.empty(( 4, 3))"),
            ("_compiled", "surface_wrench_systems", "fr = np.zeros((12, 4))"),
            ("_compiled", "surface_wrench_systems", "fr = np.zeros(( 13, 3))"),
            ("_compiled", "surface_wrench_systems", "arm = np.empty( 4)"),
            ("_compiled", "surface_wrench_systems", "f = np.empty( 4)"),
            ("_compiled", "surface_wrench_systems", "fd = np.empty( 4)"),
            ("_compiled", "surface_wrench_systems", "tq = np.empty( 4)"),
            ("_compiled", "surface_sites", "fr = np.zeros(( 13, 3))"),
            ("_compiled", "surface_sites", "fr = np.zeros((12, 4))"),
            ("_compiled", "_distance_error", "point = np.zeros( 7)"),
            ("_compiled", "distance_gradient", "point = np.zeros( 7)"),
            ("_compiled", "distance_gradient", "res = np.zeros( 7)"),
        ),
    ),
    (
        (
            "a one-dimensional array's shape[-1] is its shape[0] (singular values, free contacts,"
            " sites, residuals); full_matrices=True adds left singular vectors past the singular"
            " values, read only up to their count, and leaves the values as they are"
        ),
        (
            ("_compiled", "task_evaluation_well_set", "if sv.shape[ -1] == 0 or not sv[0] > 0:"),
            ("_compiled", "task_evaluation_well_set", "for b in range(sv.shape[ -1] - 1):"),
            ("_compiled", "task_evaluation_well_set", "for b in range(sv.shape[ -1]):"),
            ("_compiled", "_error_in_basis", "r = sv.shape[ -1]"),
            ("_compiled", "_error_in_basis", "if norms.shape[ -1] > t:"),
            ("_compiled", "error_gradient", "if k == 0 or nreq == 0 or free.shape[ -1] == 0:"),
            ("_compiled", "error_gradient", "if sv.shape[ -1] == 0 or not sv[0] > 0:"),
            ("_compiled", "error_gradient", "for f in range(free.shape[ -1]):"),
            ("_compiled", "_kept_basis", "for b in range(sv.shape[ -1]):"),
            ("_compiled", "surface_wrench_systems", "k = u.shape[ -1]"),
            ("_compiled", "surface_sites", "k = u.shape[ -1]"),
            ("_compiled", "_rank", "for b in range(sv.shape[ -1]):"),
            ("_compiled", "distance_evaluation", "for t in range(d2.shape[ -1]):"),
            ("_compiled", "_left_singular", "u, sv, _ = np.linalg.svd(w_mat, full_matrices=True)"),
            (
                "_compiled",
                "task_evaluation_well_set",
                "u, sv, _ = np.linalg.svd(w_mat, full_matrices=True)",
            ),
            ("_compiled", "_rank", "sv = np.linalg.svd(w_mat, full_matrices=True)[1]"),
        ),
    ),
    (
        (
            "the paper's gradient and the rank return early on what the general code gives as"
            " well: with no contact the SVD's singular values are empty and the next guard returns"
            " zeros; with no requirement or no free contact the sums are empty (zeros); with W = 0"
            " (σ_max = 0) no singular value is above the rank tolerance, no basis vector is kept"
            " and the gradient is zeros, the rank 0; counts are never negative (<= 0 is == 0; < 0"
            " and == -1 never hold), singular values neither (>= 0 and > -1 always hold)"
        ),
        (
            ("_compiled", "error_gradient", "if k == 0 or nreq == 0 or free.shape[0] < 0:"),
            ("_compiled", "error_gradient", "if k == 0 or nreq == 0 and free.shape[0] == 0:"),
            ("_compiled", "error_gradient", "if k == -1 or nreq == 0 or free.shape[0] == 0:"),
            ("_compiled", "error_gradient", "if k <= 0 or nreq == 0 or free.shape[0] == 0:"),
            ("_compiled", "error_gradient", "if k == 0 or nreq <= 0 or free.shape[0] == 0:"),
            ("_compiled", "error_gradient", "if k == 0 or nreq == -1 or free.shape[0] == 0:"),
            ("_compiled", "error_gradient", "if k == 0 or nreq == 0 or free.shape[0] <= 0:"),
            ("_compiled", "error_gradient", "if k < 0 or nreq == 0 or free.shape[0] == 0:"),
            ("_compiled", "error_gradient", "if k == 0 or nreq == 0 or free.shape[0] == -1:"),
            ("_compiled", "error_gradient", "if k == 0 and nreq == 0 or free.shape[0] == 0:"),
            ("_compiled", "error_gradient", "if sv.shape[0] == 0 and not sv[0] > 0:"),
            ("_compiled", "error_gradient", "if sv.shape[0] == -1 or not sv[0] > 0:"),
            ("_compiled", "error_gradient", "if sv.shape[0] == 0 or not sv[0] >= 0:"),
            ("_compiled", "error_gradient", "if sv.shape[0] <= 0 or not sv[0] > 0:"),
            ("_compiled", "error_gradient", "if sv.shape[0] < 0 or not sv[0] > 0:"),
            ("_compiled", "error_gradient", "if sv.shape[0] == 0 or not sv[0] > -1:"),
            ("_compiled", "_rank", "if w_mat.shape[1] <= 0:"),
            ("_compiled", "_rank", "if not sv[0] >= 0:"),
            ("_compiled", "_rank", "if not sv[0] > -1:"),
            (
                "_compiled",
                "_error_in_basis",
                "keep[b] = sv[b] > rank_tolerance * sv[0] and sv[0] >= 0",
            ),
            (
                "_compiled",
                "_error_in_basis",
                "keep[b] = sv[b] > rank_tolerance * sv[0] and sv[0] != 0",
            ),
            (
                "_compiled",
                "_error_in_basis",
                "keep[b] = sv[b] > rank_tolerance * sv[0] and sv[0] > -1",
            ),
        ),
    ),
    (
        (
            "a deferred evaluation (a NaN error) is answered by the numpy definition: the binding"
            " returns DECLINED and never reads the rank beside the NaN"
        ),
        (
            ("_compiled", "task_evaluation_well_set", "return np.nan, -1, norms"),
            ("_compiled", "task_evaluation_well_set", "return np.nan, 1, norms"),
        ),
    ),
    (
        (
            "a strict comparison made non-strict, or the reverse, against a computed threshold (a"
            " singular value against 1e-9 σ_max, a gap against 1e-6 σ_max or λ_max, λ_min against"
            " 1e-2 λ_max, Newton's residual against its tolerance, a gradient norm against the"
            " 1e-12 flat floor, d² against MET²) differs only where both sides are the same"
            " double, which none of these quantities is made to be"
        ),
        (
            (
                "_compiled",
                "task_evaluation_well_set",
                "if sv[b + 1] > rank_tolerance * sv[0] and sv[b] - sv[b + 1] < 1e-6 * sv[0]:",
            ),
            (
                "_compiled",
                "task_evaluation_well_set",
                "if sv[b + 1] >= rank_tolerance * sv[0] and sv[b] - sv[b + 1] <= 1e-6 * sv[0]:",
            ),
            ("_compiled", "task_evaluation_well_set", "if sv[b] >= rank_tolerance * sv[0]:"),
            (
                "_compiled",
                "_error_in_basis",
                "keep[b] = sv[b] >= rank_tolerance * sv[0] and sv[0] > 0",
            ),
            ("_compiled", "_kept_basis", "keep[b] = sv[b] >= rank_tolerance * sv[0]"),
            ("_compiled", "_rank", "if sv[b] >= rank_tolerance * sv[0]:"),
            (
                "_compiled",
                "_gram_singular",
                "separated = separated and lam[b + 1] - lam[b] >= 1e-6 * lam[5]",
            ),
            ("_compiled", "_gram_singular", "if not (lam[0] >= 1e-2 * lam[5] and separated):"),
            (
                "_compiled",
                "_newton",
                "if math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) <= tol:",
            ),
            ("_compiled", "follow_contacts", "if norm >= flat:"),
            (
                "_compiled",
                "distance_gradient",
                "coef = -1.0 / math.sqrt(d2) if d2 >= MET * MET else 0.0",
            ),
            ("_compiled", "reach_rows", "if not (res < tol and value > 0):"),
        ),
    ),
    (
        (
            "loop indices and kinds take only the values their loops and callers give: q and dq"
            " are 0 or 1 (<= 0 is == 0), j runs 0..4 past the branches before it (j <= 1 after j"
            " == 0 is j == 1), kind is 0 or 1; a triangular loop run one row further (range(7)"
            " over range(i, 6), range(4) over range(i, 3)) adds an empty range; a third pass over"
            " the site derivatives repeats the v pass, assigning the same values"
        ),
        (
            ("_compiled", "error_gradient", "d = dwu[c] if q <= 0 else dwv[c]"),
            ("_compiled", "distance_gradient", "dw = dwu if q <= 0 else dwv"),
            ("_compiled", "surface_wrench_systems", "pd = p_u if dq <= 0 else p_v"),
            ("_compiled", "surface_wrench_systems", "if dq <= 0:"),
            ("_compiled", "surface_wrench_systems", "dst = out_u if dq <= 0 else out_v"),
            ("_compiled", "_columns", "if j <= 0:"),
            ("_compiled", "_columns", "elif j <= 1:"),
            ("_compiled", "_columns", "elif j <= 2:"),
            ("_compiled", "_columns", "elif j <= 3:"),
            ("_compiled", "_site_frame", "if kind <= 0:"),
            ("_compiled", "surface_wrench_systems", "for dq in range( 3):"),
            ("_compiled", "_basis_derivative", "for i in range( 7):"),
            ("_compiled", "_gram_singular", "for i in range( 7):"),
            ("_compiled", "_jjt", "for i in range( 4):"),
        ),
    ),
    (
        (
            "a capability counts a contact only where its best column's projection is positive: a"
            " running maximum started at 0 rather than −∞, or with another first index, changes"
            " only a best that is not positive (the first column always beats −∞); where T·b = 0"
            " the sign is 0 and each term the capability enters (the magnitude min(cap, 0) = 0,"
            " the derivative terms) is multiplied by it, whatever x, best or the columns added"
            " there; elsewhere a best of exactly 0 is a projection of exactly 0"
        ),
        (
            ("_compiled", "_error_in_basis", "hi, lo = not np.inf, np.inf"),
            ("_compiled", "_capabilities", "top = not np.inf"),
            ("_compiled", "_capabilities", "arg = 1"),
            ("_compiled", "_capabilities", "arg = -1"),
            ("_compiled", "_capabilities", "x = s_tb * along[b, c, col] if s_tb != 0 else -1.0"),
            ("_compiled", "_capabilities", "x = s_tb * along[b, c, col] if s_tb != 0 else 1.0"),
            ("_compiled", "error_gradient", "if best[t, b, c] >= 0:"),
            ("_compiled", "_capabilities", "if top >= 0:"),
        ),
    ),
    (
        (
            "the kept basis vectors are a prefix (singular values descend and are kept above one"
            " threshold): leaving the loop at the first one not kept skips the same ones; along =="
            " 0 was skipped just before, so >= 0 is > 0 there"
        ),
        (
            ("_compiled", "_error_in_basis", "break"),
            ("_compiled", "_error_in_basis", "sign = 1.0 if along >= 0 else -1.0"),
            (
                "_compiled",
                "_error_in_basis",
                "mag = min(cap_pos[b] if along >= 0 else cap_neg[b], abs(along))",
            ),
        ),
    ),
    (
        (
            "the candidate evaluations discard the derivative wrenches (w, _, _): computed or"
            " not, they are never read"
        ),
        (
            (
                "_compiled",
                "surface_task_evaluation",
                "w, _, _ = surface_wrench_systems(kind, radius, u, v,"
                " friction, columns, rho, center, True)",
            ),
            (
                "_compiled",
                "surface_distance_evaluation",
                "w, _, _ = surface_wrench_systems(kind, radius, u, v,"
                " friction, columns, rho, center, True)",
            ),
            (
                "_compiled",
                "surface_distance_error",
                "w, _, _ = surface_wrench_systems(kind, radius, u, v,"
                " friction, columns, rho, center, True)",
            ),
        ),
    ),
    (
        (
            "the null-space climb uses the index gradient only through its direction g / |g| (and"
            " |g| against the 1e-12 flat floor): the central difference divided by another"
            " positive constant (h, 3h, 2 mod h) gives the same climb"
        ),
        (
            ("_compiled", "follow_contacts", "grad[q] = (plus - minus) / ( 1 * h)"),
            ("_compiled", "follow_contacts", "grad[q] = (plus - minus) / (2 % h)"),
            ("_compiled", "follow_contacts", "grad[q] = (plus - minus) / ( 3 * h)"),
        ),
    ),
    (
        (
            "with fewer than six columns W Wᵀ is singular and fails the conditioning test anyway"
            " (n < 5 lets five through to it); declining six columns (or seven) sends those"
            " systems to the SVD, which gives their basis and error to round-off as the Gram path"
            " does (the path's bound: at most 5 times the SVD's round-off)"
        ),
        (
            ("_compiled", "_gram_singular", "if n < 5:"),
            ("_compiled", "_gram_singular", "if n == 6:"),
            ("_compiled", "_gram_singular", "if n <= 6:"),
            ("_compiled", "_gram_singular", "if n < 7:"),
        ),
    ),
    (
        (
            "the seed is the nearest reachable bin by a key round(d / bin, 3)·1e4 − v / v_max"
            " whose distance steps are 10 apart against an index term in (0, 1]: the neighbours"
            " visited in reverse along an axis are the same 27, a tie going by visit order only"
            " when two keys are the same double; the distance scaled by 1e4 ± 1, or the index term"
            " shifted, scaled or raised to a positive power by v_max (index values W³ √det J Jᵀ"
            " are under 1, v_max too), orders the keys the same; index values are never negative"
            " (not v != 0 is not v > 0)"
        ),
        (
            ("_compiled", "_seed_bin", "i, j, m = c0 - di, c1 + dj, c2 + dk"),
            ("_compiled", "_seed_bin", "i, j, m = c0 + di, c1 - dj, c2 + dk"),
            ("_compiled", "_seed_bin", "i, j, m = c0 + di, c1 + dj, c2 - dk"),
            ("_compiled", "_seed_bin", "if not v != 0:"),
            ("_compiled", "_seed_bin", "if key <= best:"),
            ("_compiled", "_seed_bin", "key = np.round(d / bin_size, 3) * 10001.0 - v / max_index"),
            ("_compiled", "_seed_bin", "key = np.round(d / bin_size, 3) * 9999.0 - v / max_index"),
            ("_compiled", "_seed_bin", "key = np.round(d / bin_size, 3) * 1e4 - v ** max_index"),
            ("_compiled", "_seed_bin", "key = np.round(d / bin_size, 3) * 1e4 - v + max_index"),
            ("_compiled", "_seed_bin", "key = np.round(d / bin_size, 3) * 1e4 - v - max_index"),
            ("_compiled", "_seed_bin", "key = np.round(d / bin_size, 3) * 1e4 - v * max_index"),
        ),
    ),
    (
        (
            "a non-finite coordinate of a point or frame shift reaches all three coordinates of"
            " Rᵀ(p − t) through the sums (∞·0 is NaN, ∞ plus a finite number ∞): any one"
            " coordinate's test, or any and/or of the three, decides alike (frames are rotations,"
            " finite)"
        ),
        (
            (
                "_compiled",
                "reach_rows",
                "if not (np.isfinite(p[0]) and np.isfinite(p[1]) and np.isfinite(p[ 1])):",
            ),
            (
                "_compiled",
                "reach_rows",
                "if not (np.isfinite(p[0]) and np.isfinite(p[1]) or np.isfinite(p[2])):",
            ),
            (
                "_compiled",
                "reach_rows",
                "if not (np.isfinite(p[ -1]) and np.isfinite(p[1]) and np.isfinite(p[2])):",
            ),
            (
                "_compiled",
                "reach_rows",
                "if not (np.isfinite(p[ 1]) and np.isfinite(p[1]) and np.isfinite(p[2])):",
            ),
            (
                "_compiled",
                "reach_rows",
                "if not (np.isfinite(p[0]) or np.isfinite(p[1]) and np.isfinite(p[2])):",
            ),
            (
                "_compiled",
                "reach_rows",
                "if not (np.isfinite(p[0]) and np.isfinite(p[ 2]) and np.isfinite(p[2])):",
            ),
            (
                "_compiled",
                "reach_rows",
                "if not (np.isfinite(p[0]) and np.isfinite(p[ 0]) and np.isfinite(p[2])):",
            ),
        ),
    ),
    (
        ("at s = 1 the raised cosine (cos π + 1)/2 is 0, the value beyond"),
        (
            (
                "_compiled",
                "_weight",
                "return (math.cos(math.pi * s) + 1.0) / 2.0 if s < 1.0 else 0.0",
            ),
        ),
    ),
    (
        (
            "the clearance's kinds are 0 (cylinder) and 1 (sphere): >= 1 is == 1; a half length"
            " is never NaN (!= inf is < inf), and for an infinite one the finite formula gives d"
            " itself: the axial term is −∞, outside = max(d, 0), and max(d, 0) + min(d, 0) = d"
        ),
        (
            ("_compiled", "_link_clearance", "if surface_kind >= 1:"),
            ("_compiled", "_link_clearance", "if half_length != np.inf:"),
            ("_compiled", "_link_clearance", "if half_length <= np.inf:"),
        ),
    ),
    (
        (
            "once within the tolerance each remaining step is skipped (continue) and the error"
            " stays as it is: the posture that breaking out leaves"
        ),
        (("_compiled", "_newton", "continue"),),
    ),
    (
        (
            "a[:, c·m − col] runs over every column once (mod k·m: k·m consecutive indices): a"
            " column permutation, which leaves W Wᵀ, hence the SVD's left vectors and values that"
            " alone are read, as they are"
        ),
        (("_compiled", "error_gradient", "a[i, c * m - col] = w[c, i, col]"),),
    ),
    (
        (
            "_product_into's two calls multiply a square a (dg, u: 6 × 6), whose shape[0] is its"
            " shape[1]"
        ),
        (("_compiled", "_product_into", "for k in range(a.shape[ 0]):"),),
    ),
)
EQUIVALENT: dict[tuple[str, str, str | None], str] = {
    key: why for why, keys in _ARGUED for key in keys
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
RESULTS = ROOT / "benchmarks" / "mutation"

# Equivalent by construction, each class argued once and recognised from the source's syntax
# tree (see :func:`static_equivalence`).
ANNOTATION = (
    "an annotation: under `from __future__ import annotations` it is a string never evaluated"
)
KEYWORD_MARKER = (
    "the keyword-only marker `*` made the positional-only marker `/`: every call the original"
    " accepts still binds each argument to the same parameter (the parameters before the marker"
    " are passed by position only; a call that named one would be a TypeError, and a test kill)"
)


@dataclass(frozen=True)
class Mutant:
    """One mutation as Cosmic Ray names it, with the span of source it replaces."""

    module: str
    operator: str
    occurrence: int
    line: int
    function: str
    col: int = 0
    end_line: int = 0
    end_col: int = 0

    @property
    def path(self) -> str:
        return f"mansoc/domain/{self.module}.py"

    @property
    def key(self) -> str:
        return f"{self.operator}#{self.occurrence}"


@dataclass(frozen=True)
class Outcome:
    mutant: Mutant
    outcome: str  # killed | survived | equivalent
    diff: str
    seconds: float
    tests: int = 0  # how many tests ran against it (0: no test executes its line)
    why: str = ""  # the argument, for an equivalent mutant
    when: str = ""  # when it was tested (UTC)


@dataclass(frozen=True)
class LineCoverage:
    """Which tests execute which line of one module (``""``: at import), and each test's time."""

    lines: dict[int, frozenset[str]]
    durations: dict[str, float]

    def tests_for(self, span: range | None) -> tuple[str, ...]:
        """The node ids that execute any line of ``span``, fastest first: every test when one
        of those lines runs at import (or ``span`` is unknown), none when no test runs it."""
        if span is None:
            ran: set[str] = {""}
        else:
            ran = set().union(*(self.lines.get(n, frozenset()) for n in span))
        chosen = set(self.durations) if "" in ran else ran
        return tuple(sorted(chosen, key=lambda t: (self.durations.get(t, 0.0), t)))


def _copy(dst: Path, origin: Path | None = None) -> None:
    """The repository's files (tracked and new, as they are now) into ``dst``; or those of
    ``origin``, such a copy already made."""
    if origin is not None:
        shutil.copytree(origin, dst, dirs_exist_ok=True)
        return
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"],
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout.split()  # fmt: skip
    for name in files:
        src = ROOT / name
        if src.is_file() and not name.startswith("benchmarks/mutation/"):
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
        f'test-command = "{_PYTEST}"\n'
        "[cosmic-ray.distributor]\n"
        'name = "local"\n'
        "[cosmic-ray.filters.operators-filter]\n"
        f"exclude-operators = {json.dumps(list(_EXCLUDED_OPERATORS))}\n"
    )
    return config


_PYTEST_ARGS = ("-x", "-q", "-p", "no:cacheprovider", "-p", "no:xdist", "-p", "no:randomly")
_PYTEST = f"{BIN / 'python'} -m pytest {' '.join(_PYTEST_ARGS)}"


def _env(module: str = "", jit_off: bool = False) -> dict[str, str]:
    """The tests' environment for a mutant of ``module``: numba's JIT off for a line of
    :data:`JIT_PARTS` (``jit_off``), the numpy path for the rest of a module in it."""
    # Bounds checks in the compiled kernels: a mutant that writes past a scratch array raises
    # instead of corrupting memory silently.
    env = {**os.environ, "HYPOTHESIS_PROFILE": "mutation", "NUMBA_BOUNDSCHECK": "1"}
    env["MANSOC_TEST_ORDER"] = "given"  # fastest first, not the suite's slow tests first
    env.pop("PYTEST_XDIST_WORKER", None)
    env.pop("NUMBA_DISABLE_JIT", None)
    env.pop("MANSOC_KERNELS", None)
    if jit_off:
        env["NUMBA_DISABLE_JIT"] = "1"
    elif JIT_PARTS.get(module, ()) is not None and module in JIT_PARTS:
        env["MANSOC_KERNELS"] = "numpy"
    return env


def compiles(mutant: Mutant) -> bool:
    """Whether ``mutant`` removes a decorator of the kernels' own module: with the JIT off it
    is the same program (``_jit`` is the identity), so it runs with the JIT on, where a
    compiled kernel calling the undecorated helper fails to compile — against every test of
    the module, the failure coming before any line runs that coverage could attribute."""
    return (
        mutant.operator == "core/RemoveDecorator"
        and mutant.module in JIT_PARTS
        and JIT_PARTS[mutant.module] is None
    )


def jit_lines(module: str, source: str) -> frozenset[int]:
    """The lines of ``module``'s :data:`JIT_PARTS` functions in ``source``, and of any
    decorator that names one of them (every line of the kernels' own module)."""
    if module in JIT_PARTS and JIT_PARTS[module] is None:
        return frozenset(range(1, source.count("\n") + 2))
    names = set((JIT_PARTS.get(module) or ((), ()))[0])
    lines: set[int] = set()
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        if node.name in names:
            start = min([d.lineno for d in node.decorator_list] + [node.lineno])
            lines.update(range(start, (node.end_lineno or node.lineno) + 1))
        for d in node.decorator_list:
            if {n.id for n in ast.walk(d) if isinstance(n, ast.Name)} & names:
                lines.update(range(d.lineno, (d.end_lineno or d.lineno) + 1))
    return frozenset(lines)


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
        (line_no, col), (end_line, end_col) = m["start_pos"], m["end_pos"]
        out.append(
            Mutant(module, m["operator_name"], int(m["occurrence"]), int(line_no),
                   m.get("definition_name") or "", int(col), int(end_line), int(end_col))
        )  # fmt: skip
    # Cosmic Ray's dump comes in the order of its random job ids: the source's order instead,
    # so that a seeded sample is the same mutants for the same source.
    return sorted(out, key=lambda m: (m.line, m.operator, m.occurrence))


def line_coverage(
    module: str, workdir: Path, tests: Sequence[str] | None = None, jit_off: bool = False
) -> LineCoverage:
    """Run the tests covering ``module`` once under Coverage.py (benchmarks/mutation_coverage)
    in the environment its mutants are tested in (:func:`_env`): the tests that execute each
    of its lines."""
    out = workdir / f"coverage-{module}{'-jit-off' if jit_off else ''}.json"
    env = {**_env(module, jit_off), "MANSOC_MUTATION_COVERAGE": str(out)}
    files = list(MODULES[module] if tests is None else tests)
    done = subprocess.run(
        [*_PYTEST.split(), "-p", "benchmarks.mutation_coverage", *files],
        cwd=workdir, env=env, capture_output=True, text=True,
    )  # fmt: skip
    if done.returncode != 0 or not out.exists():
        raise RuntimeError(f"{module}: the unmutated tests fail:\n{done.stdout[-3000:]}")
    data = json.loads(out.read_text())
    by_line = data["lines"].get(f"mansoc/domain/{module}.py", {})
    return LineCoverage(
        {int(k): frozenset(v) for k, v in by_line.items()},
        {k: float(v) for k, v in data["durations"].items()},
    )


def statement_spans(source: str) -> dict[int, range]:
    """For each line, the lines of the innermost statement holding it: a simple statement's
    every line, a compound statement's header (up to its body)."""
    spans: dict[int, range] = {}
    for node in ast.walk(_syntax(source)):
        if not isinstance(node, ast.stmt):
            continue
        first = min([node.lineno, *(d.lineno for d in getattr(node, "decorator_list", []))])
        end = node.end_lineno or node.lineno
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.stmt):
            end = max(node.lineno, body[0].lineno - 1)
        span = range(first, end + 1)
        for n in span:
            if n not in spans or len(span) < len(spans[n]):
                spans[n] = span
    return spans


@functools.lru_cache(maxsize=4)
def _syntax(source: str) -> ast.Module:
    """The module's syntax tree, parsed once for all its mutants."""
    return ast.parse(source)


def static_equivalence(mutant: Mutant, source: str) -> str | None:
    """The argument when ``mutant`` is equivalent by construction: it changes an annotation
    (in a module that never evaluates them), or the keyword-only marker into ``/``."""
    tree = _syntax(source)
    lazy = any(
        isinstance(n, ast.ImportFrom)
        and n.module == "__future__"
        and any(a.name == "annotations" for a in n.names)
        for n in tree.body
    )
    at = (mutant.line, mutant.col)
    stop = (mutant.end_line or mutant.line, mutant.end_col)

    def inside(node: ast.AST) -> bool:
        lo = (node.lineno, node.col_offset)  # type: ignore[attr-defined]
        hi = (node.end_lineno, node.end_col_offset)  # type: ignore[attr-defined]
        return lo <= at and stop <= hi

    for node in ast.walk(tree):
        annotations: list[ast.expr | None] = []
        if isinstance(node, ast.arg):
            annotations.append(node.annotation)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            annotations.append(node.returns)
        elif isinstance(node, ast.AnnAssign):
            annotations.append(node.annotation)
        if lazy and any(a is not None and inside(a) for a in annotations):
            return ANNOTATION
        if (
            isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and mutant.operator == "core/ReplaceBinaryOperator_Mul_Div"
            and node.args.kwonlyargs
            and node.args.vararg is None
        ):
            before = [*node.args.posonlyargs, *node.args.args]
            after = node.args.kwonlyargs[0]
            lo = (node.lineno, node.col_offset)
            if before:
                ends: list[ast.arg | ast.expr] = [before[-1], *node.args.defaults[-1:]]
                lo = max((e.end_lineno or 0, e.end_col_offset or 0) for e in ends)
            if lo <= at and stop <= (after.lineno, after.col_offset):
                return KEYWORD_MARKER
    return None


def _mutated_text(diff: str) -> str:
    """The line as the mutant has it (``del <line>`` for a line it removes): what
    :data:`EQUIVALENT` is keyed by."""
    lines = [re.sub(r"\s+#.*$", "", line) for line in diff.splitlines()]  # no comment
    added = [line[1:].strip() for line in lines if line.startswith("+")]
    if added:
        return added[0]
    removed = [line[1:].strip() for line in lines if line.startswith("-") and line[1:].strip()]
    return f"del {removed[0]}" if removed else ""


def classify(outcome: Outcome) -> Outcome:
    """``outcome`` with a survivor argued equivalent in :data:`EQUIVALENT` marked so."""
    m = outcome.mutant
    if outcome.outcome == "survived":
        mutated = _mutated_text(outcome.diff)
        why = EQUIVALENT.get((m.module, m.function, mutated)) or EQUIVALENT.get(
            (m.module, m.function, None)
        )
        if why is not None:
            return dataclasses.replace(outcome, outcome="equivalent", why=why)
    return outcome


def _mutate(source: str, mutant: Mutant) -> str | None:
    """The module's source with ``mutant`` applied (Cosmic Ray's operator), None if it has none."""
    from cosmic_ray.mutating import mutate_code  # type: ignore[import-untyped]
    from cosmic_ray.plugins import get_operator  # type: ignore[import-untyped]

    code = mutate_code(source, get_operator(mutant.operator)(), mutant.occurrence)
    return None if code is None else str(code)


class _ForkServer:
    """A worker's pytest runs, each forked from a process that imported the tests' third-party
    dependencies once (``benchmarks/mutation_forkserver.py``): the same run as a fresh
    ``python -m pytest`` in the mutant's directory and environment, a second or more sooner."""

    def __init__(
        self, cwd: Path = ROOT, env: dict[str, str] | None = None, timeout: float = TIMEOUT_S
    ) -> None:
        self._timeout = timeout
        self._proc = subprocess.Popen(
            [str(BIN / "python"), "-m", "benchmarks.mutation_forkserver"],
            cwd=cwd, env=_env() if env is None else env, stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip

    def failed(self, tests: Sequence[str], cwd: Path, env: dict[str, str]) -> bool:
        """Whether pytest fails on ``tests`` in ``cwd`` (or outlives the timeout): a kill."""
        assert self._proc.stdin is not None
        assert self._proc.stdout is not None
        request = {"cwd": str(cwd), "env": env, "args": [*_PYTEST_ARGS, *tests],
                   "timeout": self._timeout}  # fmt: skip
        self._proc.stdin.write(json.dumps(request) + "\n")
        self._proc.stdin.flush()
        reply = self._proc.stdout.readline()
        if not reply:
            raise RuntimeError("the mutation fork server stopped")
        return bool(json.loads(reply)["failed"])

    def close(self) -> int:
        """End the server; its exit code."""
        if self._proc.stdin is not None:
            self._proc.stdin.close()
        return self._proc.wait()


def _test(
    workdir: Path, mutant: Mutant, tests: Sequence[str], server: _ForkServer, jit_off: bool = False
) -> Outcome:
    """Apply ``mutant`` in ``workdir``, run ``tests`` (node ids) against it in its
    environment (:func:`_env`) through ``server``, restore."""
    t0 = time.perf_counter()
    path = workdir / mutant.path
    source = path.read_text()
    mutated = _mutate(source, mutant)
    if mutated is None:
        raise RuntimeError(f"{mutant}: Cosmic Ray has no such mutation of the source")
    diff = "\n".join(
        line
        for line in difflib.unified_diff(source.split("\n"), mutated.split("\n"), lineterm="")
        if line.startswith(("+", "-")) and not line.startswith(("+++", "---"))
    )
    why = static_equivalence(mutant, source)
    if why is not None:
        return Outcome(mutant, "equivalent", diff, time.perf_counter() - t0, 0, why)
    try:
        compile(mutated, mutant.path, "exec")
    except SyntaxError:  # code that cannot run: Cosmic Ray's "incompetent", a kill
        return Outcome(mutant, "killed", diff, time.perf_counter() - t0, 0)
    if not tests:
        return classify(Outcome(mutant, "survived", diff, time.perf_counter() - t0, 0))
    env = {**_env(mutant.module, jit_off), "PYTHONDONTWRITEBYTECODE": "1"}
    try:
        path.write_text(mutated)
        killed = server.failed(tests, workdir, env)
    finally:
        path.write_text(source)
    outcome = Outcome(mutant, "killed" if killed else "survived", diff,
                      time.perf_counter() - t0, len(tests))  # fmt: skip
    return classify(outcome)


def run_mutants(
    chosen: Sequence[Mutant],
    workers: int = 2,
    on_done: Callable[[Outcome], None] | None = None,
    tests: dict[str, tuple[str, ...]] | None = None,
    select: bool = True,
    origin: Path | None = None,
) -> list[Outcome]:
    """Test every mutant of ``chosen``, ``workers`` at a time, each worker in a copy of the
    repository (or of ``origin``, a copy of it) of its own, against the tests (of
    ``tests[module]`` where given, else of :data:`MODULES`) that execute the mutated
    statement; against all of them unless ``select``."""
    root = ROOT if origin is None else origin
    files = {m.module: (tests or {}).get(m.module, MODULES[m.module]) for m in chosen}
    sources = {module: (root / f"mansoc/domain/{module}.py").read_text() for module in files}
    jit = {module: jit_lines(module, sources[module]) for module in files}
    jit_off = {m: m.line in jit[m.module] and not compiles(m) for m in chosen}
    # Each module's tests for its mutants with the JIT on (False) and off (True).
    runs = {
        module: {
            False: tuple(files[module]),
            True: tuple(f for f in (JIT_PARTS.get(module) or ((), ()))[1] if f in files[module])
            or tuple(files[module]),
        }
        for module in files
    }
    selected = {m: runs[m.module][jit_off[m]] for m in chosen}
    if select:
        with tempfile.TemporaryDirectory(prefix="mansoc-mutation-coverage-") as tmp:
            _copy(Path(tmp), origin)
            for module in files:
                spans = statement_spans(sources[module])
                mine = [m for m in chosen if m.module == module and not compiles(m)]
                covs = {
                    off: line_coverage(module, Path(tmp), runs[module][off], jit_off=off)
                    for off in sorted({jit_off[m] for m in mine})
                }
                for m in mine:
                    selected[m] = covs[jit_off[m]].tests_for(spans.get(m.line))
    jobs: queue.Queue[Mutant] = queue.Queue()
    for m in chosen:
        jobs.put(m)
    results: list[Outcome] = []
    lock = threading.Lock()

    def work() -> None:
        with tempfile.TemporaryDirectory(prefix="mansoc-mutation-") as tmp:
            copy = Path(tmp)
            _copy(copy, origin)
            server = _ForkServer()
            try:
                while True:
                    try:
                        mutant = jobs.get_nowait()
                    except queue.Empty:
                        return
                    outcome = _test(copy, mutant, selected[mutant], server, jit_off[mutant])
                    with lock:
                        results.append(outcome)
                        if on_done is not None:
                            on_done(outcome)
            finally:
                server.close()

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


def shuffled(todo: Sequence[Mutant], seed: str) -> list[Mutant]:
    """``todo`` in a seeded random order: a run stopped part-way has tested a uniform sample of
    the module's mutants, not its first functions."""
    order = list(todo)
    random.Random(seed).shuffle(order)
    return order


def interval(killed: int, survived: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson's 95 % interval for the score of a module from a uniform sample of its mutants."""
    n = killed + survived
    if n == 0:
        return 0.0, 1.0
    p = killed / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def score(outcomes: Sequence[Outcome]) -> tuple[int, int, int, float]:
    """Killed, survived, equivalent, and the score killed / (killed + survived)."""
    killed = sum(o.outcome == "killed" for o in outcomes)
    survived = sum(o.outcome == "survived" for o in outcomes)
    equivalent = sum(o.outcome == "equivalent" for o in outcomes)
    counted = killed + survived
    return killed, survived, equivalent, (killed / counted if counted else 1.0)


# The store: one JSON-lines file per module, a header naming the source it was run on, then one
# record per mutant. A whole run takes hours; a run resumes where the last stopped, and only a
# change to the module's source starts it afresh.


def _digest(module: str, root: Path = ROOT) -> str:
    return hashlib.sha256((root / f"mansoc/domain/{module}.py").read_bytes()).hexdigest()[:16]


def _record(o: Outcome) -> dict[str, object]:
    return {
        "mutant": dataclasses.asdict(o.mutant),
        "outcome": o.outcome,
        "diff": o.diff,
        "seconds": round(o.seconds, 2),
        "tests": o.tests,
        "why": o.why,
        "when": o.when or f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M}",
    }


def _store_file(module: str, store: Path) -> Path:
    return store / f"{module}.jsonl.gz"


def _stored_lines(path: Path) -> list[str]:
    """A store's complete lines: a run killed while writing leaves its last record cut short
    (a gzip member or a line unfinished), which is dropped."""
    lines: list[str] = []
    try:
        with gzip.open(path, "rt") as f:
            lines.extend(f)
    except EOFError:
        pass
    return [line for line in lines if line.endswith("\n")]


def load(module: str, store: Path = RESULTS) -> tuple[int, dict[str, Outcome]]:
    """The stored outcomes of ``module`` for its present source (keyed by :attr:`Mutant.key`)
    and how many mutants it has; nothing when the source has changed since."""
    path = _store_file(module, store)
    if not path.exists():
        return 0, {}
    lines = _stored_lines(path)
    header = json.loads(lines[0])
    if header.get("source") != _digest(module):
        return 0, {}
    out: dict[str, Outcome] = {}
    for line in lines[1:]:
        r = json.loads(line)
        o = classify(
            Outcome(Mutant(**r["mutant"]), r["outcome"], r["diff"], r["seconds"],
                    r["tests"], r["why"], r["when"])
        )  # fmt: skip
        out[o.mutant.key] = o
    return int(header["mutants"]), out


def _open_store(
    module: str, total: int, store: Path, fresh: bool, root: Path
) -> dict[str, Outcome]:
    """The outcomes stored for ``module``'s source; a new store (none) when there are none, the
    source changed, or ``fresh``. A store kept is first rewritten as one gzip stream: each
    outcome is appended as a stream of its own, which compresses poorly."""
    store.mkdir(parents=True, exist_ok=True)
    path = _store_file(module, store)
    stored = {} if fresh else load(module, store)[1]
    lines = (
        _stored_lines(path)
        if stored
        else [json.dumps({"source": _digest(module, root), "mutants": total}) + "\n"]
    )
    with gzip.open(path, "wt") as f:
        f.writelines(lines)
    return stored


def _append(o: Outcome, store: Path) -> None:
    with gzip.open(_store_file(o.mutant.module, store), "at") as f:
        f.write(json.dumps(_record(o)) + "\n")


def report(store: Path = RESULTS) -> str:
    """benchmarks/MUTATION.md from the stored outcomes of every module."""
    lines = [
        "# Mutation testing (`make mutation`)",
        "",
        f"- Cosmic Ray {_version()}; benchmarks/mutation.py. Each mutant against the tests that"
        " execute its statement (Coverage.py, benchmarks/mutation_coverage.py), fastest first,"
        " under the Hypothesis profile `mutation` (20 derandomised examples).",
        "- score = killed / (killed + survived). An equivalent mutant counts for neither: by"
        " construction (an annotation, the keyword-only marker) or argued one by one in"
        " `EQUIVALENT` (benchmarks/mutation.py). *Uncovered*: survivors no test executes.",
        "- Results are kept in benchmarks/mutation/ per module and resumed; a change to the"
        " module's source starts it afresh.",
        "- A run tests its mutants in a seeded random order, so a module run *in part* has"
        " tested a uniform sample of them; its score is followed by Wilson's 95 % interval.",
        "",
        "| module | mutants | tested | killed | survived (uncovered) | equivalent | score | run |",
        "|---|---|---|---|---|---|---|---|",
    ]
    survivors: list[str] = []
    argued: dict[str, list[Outcome]] = {}
    for module in MODULES:
        total, stored = load(module, store)
        outcomes = list(stored.values())
        if not outcomes:
            lines.append(f"| {module} | | 0 | | | | | not run |")
            continue
        k, s, e, sc = score(outcomes)
        uncovered = sum(o.outcome == "survived" and o.tests == 0 for o in outcomes)
        when = max(o.when for o in outcomes)
        whole = len(outcomes) >= total
        state = "whole" if whole else "in part"
        shown = f"{100 * sc:.1f} %"
        if not whole:
            lo, hi = interval(k, s)
            shown += f" ({100 * lo:.1f}–{100 * hi:.1f})"
        lines.append(
            f"| {module} | {total} | {len(outcomes)} | {k} | {s} ({uncovered}) | {e} |"
            f" {shown} | {state}, {when} |"
        )
        for o in sorted(outcomes, key=lambda o: (o.mutant.line, o.mutant.key)):
            m = o.mutant
            if o.outcome == "survived":
                change = o.diff.replace("\n", " → ").replace("|", "\\|")
                tag = "" if o.tests else " *uncovered*"
                survivors.append(f"- `{module}.py:{m.line}` ({m.function}, {m.operator}){tag}:"
                                 f" `{change}`")  # fmt: skip
            elif o.outcome == "equivalent":
                argued.setdefault(o.why, []).append(o)
    lines += ["", "## Survivors", "", *(survivors or ["None."]), "", "## Equivalent mutants", ""]
    for why, group in argued.items():
        where = ", ".join(sorted({f"`{o.mutant.module}.py:{o.mutant.line}`" for o in group}))
        lines.append(f"- {len(group)} × {why}: {where}")
    return "\n".join(lines) + "\n"


def _version() -> str:
    from importlib.metadata import version

    return version("cosmic-ray")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/mutation.py", description=__doc__)
    p.add_argument("--modules", nargs="*", default=list(MODULES), choices=list(MODULES))
    p.add_argument("--sample", type=int, help="a fixed sample of N mutants per module, printed"
                   " only (the store and MUTATION.md hold whole runs)")  # fmt: skip
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--fresh", action="store_true", help="forget the stored outcomes")
    p.add_argument("--survivors", action="store_true",
                   help="test again the stored survivors (after tests were added)")  # fmt: skip
    p.add_argument("--report", action="store_true", help="only write MUTATION.md")
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "MUTATION.md")
    args = p.parse_args(argv)
    if args.report:
        args.out.write_text(report())
        return 0
    # One snapshot of the repository for the whole run: what is enumerated is what is tested,
    # and what is recorded, whatever changes in the working tree meanwhile.
    with tempfile.TemporaryDirectory(prefix="mansoc-mutation-snapshot-") as tmp:
        return _main(args, Path(tmp))


def _main(args: argparse.Namespace, snapshot: Path) -> int:
    _copy(snapshot)
    enumerated = {m: mutants(m, snapshot) for m in args.modules}
    for module in args.modules:
        everything = enumerated[module]
        if args.sample is not None:
            outcomes = run_mutants(sample(everything, args.sample), args.workers, origin=snapshot)
            k, s, e, sc = score(outcomes)
            print(f"{module}: sample of {len(outcomes)}: {k} killed, {s} survived,"
                  f" {e} equivalent: {100 * sc:.1f} %", flush=True)  # fmt: skip
            continue
        if _digest(module, snapshot) != _digest(module):
            print(f"{module}: its source changed during the run; not recorded", flush=True)
            continue
        stored = _open_store(module, len(everything), RESULTS, args.fresh, snapshot)
        todo = shuffled([
            m for m in everything
            if m.key not in stored or (args.survivors and stored[m.key].outcome == "survived")
        ], module)  # fmt: skip
        print(f"{module}: {len(todo)} of {len(everything)} mutants to test", flush=True)

        def said(o: Outcome) -> None:
            _append(o, RESULTS)
            print(f"  {o.outcome:<10} {o.mutant.line:>4} {o.mutant.operator}"
                  f" ({o.tests} tests, {o.seconds:.0f} s)", flush=True)  # fmt: skip

        run_mutants(todo, args.workers, said, origin=snapshot)
        args.out.write_text(report())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
