"""The composition root: an experiment file becomes models, a society and its log.

- :mod:`~mansoc.experiment.loading` — ``load``: the YAML validated, the domain models built;
- :mod:`~mansoc.experiment.report` — ``evaluate``'s JSON and ``summary.json``;
- :mod:`~mansoc.experiment.wiring` — the society: blackboard, agents, their serving tasks, and
  ``condition`` (the Conditioning agent alone);
- :mod:`~mansoc.experiment.session` — the hardware session: bus, proxies, command queue;
- :mod:`~mansoc.experiment.running` — ``run``: the society with its journal, session and
  summary, written to ``run.mcap``, ``summary.json`` and ``figure.png``.

The run's phases (Conditioning, execution, Actuation, the halt) are agent behaviour:
:class:`mansoc.society.agents.phases.PhaseAgent`.
"""

from __future__ import annotations

from mansoc.experiment.loading import Experiment, load, placement
from mansoc.experiment.report import arm_report, evaluate
from mansoc.experiment.running import RunOptions, RunResult, default_out_dir, run
from mansoc.experiment.wiring import condition, steady_heap

__all__ = [
    "Experiment",
    "RunOptions",
    "RunResult",
    "arm_report",
    "condition",
    "default_out_dir",
    "evaluate",
    "load",
    "placement",
    "run",
    "steady_heap",
]
