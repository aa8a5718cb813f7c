"""A shipped experiment's Actuation agent, built as a run builds it but not run (unit level)."""

from __future__ import annotations

from mansoc import experiment
from mansoc.experiment.wiring import build_society
from mansoc.society.agents.actuation import ActuationAgent
from mansoc.society.scheduler import Scheduler
from tests.conftest import CONFIGS

__all__ = ["actuation_agent"]


def actuation_agent(config: str) -> ActuationAgent:
    """``configs/<config>.yaml``'s Actuation agent; its society's helpers are closed unrun (only
    the agent's own bookkeeping is asked)."""
    exp = experiment.load(CONFIGS / f"{config}.yaml", progress=False)
    society = build_society(exp, Scheduler())
    for _, coroutine in society.helpers:
        coroutine.close()
    assert society.actuation is not None
    return society.actuation
