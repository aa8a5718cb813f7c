"""docs/architecture.md is current, and no import runs against the layering."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "docs" / "make_architecture.py"


def _module() -> object:
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_architecture", SCRIPT)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_architecture_diagrams_are_current() -> None:
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--check"], capture_output=True, text=True, cwd=ROOT
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_no_import_runs_against_the_layering() -> None:
    m = _module()
    edges = m.import_edges()  # type: ignore[attr-defined]
    assert ("experiment", "society") in edges  # the scan sees the imports at all
    assert ("society", "domain") in edges
    assert m.upward(edges) == []  # type: ignore[attr-defined]


def test_an_upward_import_is_found() -> None:
    m = _module()
    from collections import Counter

    assert m.upward(Counter({("domain", "io"): 1, ("io", "domain"): 2})) == [  # type: ignore[attr-defined]
        ("domain", "io")
    ]
