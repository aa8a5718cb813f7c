"""Condition experiments and print each outcome as one JSON line (the portability test's probe).

Run as ``python -m tests.portability_probe CONFIG...`` (or ``-``: the configs one a line on
stdin) in a subprocess whose environment picks
the BLAS core type (``OPENBLAS_CORETYPE``) or the kernel path (``MANSOC_KERNELS``); the test
compares what the subprocesses print. The first line names the BLAS in use (threadpoolctl).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from scipy.spatial.transform import Rotation
from threadpoolctl import threadpool_info

from mansoc import experiment
from mansoc.domain import kernels
from mansoc.society.blackboard import Entry

__all__ = ["outcome"]


def outcome(path: Path) -> dict[str, Any]:
    """Status, iterations, sites, hand frame and errors of conditioning ``path`` alone."""
    exp = experiment.load(path, progress=False)
    writes: list[Entry] = []
    out, cs = experiment.condition(exp, on_write=writes.append)
    frames = [e.value for e in writes if e.key == "hand_frame"]
    scores = [e.value.score for e in writes if e.key == "hand_score"]
    row: dict[str, Any] = {
        "config": path.stem,
        "status": out.status,
        "iterations": out.iterations,
        "u": [float(x) for x in cs.u],
        "v": [float(x) for x in cs.v],
        "positions": cs.frame.p.tolist(),  # on a mesh, where its contacts are (u, v are 0)
        "error": float(cs.evaluate(exp.task).error),
        "hand_score": scores[-1] if scores else None,
        "hand_position": frames[-1].position if frames else None,
        "hand_rotation": (
            Rotation.from_quat(frames[-1].quaternion_xyzw).as_matrix().tolist() if frames else None
        ),
    }
    return row


def main(argv: list[str]) -> int:
    blas = [
        {k: str(v) for k, v in lib.items() if k in ("internal_api", "version", "architecture")}
        for lib in threadpool_info()
        if lib.get("user_api") == "blas"
    ]
    print(json.dumps({"blas": blas, "kernels": kernels.enabled()}), flush=True)
    # ``-``: the configs come on stdin, one a line, each answered before the next is read (the
    # test hands them out to its probes as each finishes one).
    paths = (line.strip() for line in sys.stdin) if argv == ["-"] else iter(argv)
    for arg in paths:
        print(json.dumps(outcome(Path(arg))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
