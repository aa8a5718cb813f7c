"""What a run and an evaluation report: ``mansoc evaluate``'s JSON and ``summary.json``.

:func:`evaluate` scores the starting contact set without moving anything. :func:`summary`
builds ``summary.json`` from a finished run (:class:`RunRecord`) and decides its status: an
abort first (a proxy lost, a regrasp impossible), then a failed agent, then a failed execution,
then the actuation's outcome, then the conditioning's (docs/conventions.md lists the fields).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mansoc.domain import kernels
from mansoc.domain.conditioning import task_report
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem
from mansoc.experiment.loading import Experiment
from mansoc.experiment.session import HardwareSession
from mansoc.society.agents.conditioning import ConditioningAgent
from mansoc.society.agents.context import (
    ConditioningMemo,
    ConditioningModels,
    contacts_state,
    reach_all,
)
from mansoc.society.agents.phases import PhaseAgent
from mansoc.society.blackboard import Blackboard
from mansoc.society.scheduler import Scheduler, SupervisorResult

__all__ = ["RunRecord", "arm_report", "evaluate", "summary"]


def arm_report(models: ConditioningModels, frame: Transform | None) -> dict[str, Any] | None:
    """Whether the arm reaches ``frame`` with its joint margin, the largest margin it keeps
    there (degrees, null when out of reach) and that solution's joints (degrees); None without
    an arm or a hand."""
    arm = models.arm
    if arm is None or frame is None:
        return None
    margin = arm.margin_of(frame)
    joints = arm.joints(frame)
    return {
        "reaches": bool(margin >= arm.margin),  # what ArmBound.reaches decides
        "joint_margin_deg": math.degrees(margin) if math.isfinite(margin) else None,
        "required_margin_deg": math.degrees(arm.margin),
        "joints_deg": None if joints is None else [math.degrees(float(q)) for q in joints],
    }


def _finite_or_none(x: float) -> float | None:
    """JSON has no infinity: the task scale of a task without requirements is null."""
    return x if math.isfinite(x) else None


def _floats(a: Any) -> list[float]:
    return [float(x) for x in np.asarray(a, dtype=float).reshape(-1)]


def _contact_list(models: ConditioningModels, cs: ContactSystem) -> list[dict[str, Any]]:
    """The contacts as JSON: name, finger, fixed, u, v, position and normal (object frame)."""
    return [c.model_dump(mode="json") for c in contacts_state(models, cs, 0).contacts]


def evaluate(exp: Experiment) -> dict[str, Any]:
    """Evaluate the starting contact set: task error, rank, epsilon, residuals, finger reach."""
    ev = exp.contacts.evaluate(exp.task)
    labels = exp.task.requirement_labels()
    reaches = {r.finger: r for r in exp.finger_reaches()}
    fingers = []
    for name, finger in zip(exp.contact_names, exp.contact_fingers, strict=True):
        if finger is not None:
            fingers.append({**reaches[finger].to_json(), "contact": name})
    return {
        "name": exp.config.name,
        "task_error": exp.task.error,
        "error": ev.error,
        "rank": ev.rank,
        "epsilon": exp.contacts.epsilon,
        "task_scale": _finite_or_none(exp.contacts.task_scale(exp.task)),
        "requirements": [
            {
                "label": labels[i],
                "wrench": _floats(ev.requirements[i]),
                "residual": _floats(ev.residuals[i]),
                "error": float(ev.residual_norms2[i]),
                **({} if ev.closest is None else {"closest": _floats(ev.closest[i])}),
            }
            for i in range(ev.requirements.shape[0])
        ],
        "contacts": _contact_list(exp.models, exp.contacts),
        "fingers": fingers,
        "arm": arm_report(exp.models, exp.hand_frame),
    }


@dataclass(frozen=True, eq=False)
class RunRecord:
    """A finished run, as the summary reads it."""

    cond: ConditioningAgent
    phases: PhaseAgent
    scheduler: Scheduler
    sup: SupervisorResult
    board: Blackboard
    memo: ConditioningMemo
    session: HardwareSession | None


def _status(run: RunRecord) -> tuple[str, str]:
    outcome, phases = run.cond.outcome, run.phases
    execution = run.session.execution if run.session is not None else None
    if phases.aborted is not None:
        return "aborted", phases.aborted
    if phases.interrupted is not None:
        return "interrupted", phases.interrupted
    if run.sup.status == "failed" or outcome is None:
        return "failed", f"agent {run.sup.agent} failed: {run.sup.error}"
    if execution is not None and not execution["ok"]:
        return "failed", f"execution failed at {execution['failed_step']}: {execution['error']}"
    if phases.actuation_outcome is not None:
        return phases.actuation_outcome.status, phases.actuation_outcome.reason
    return outcome.status, outcome.reason


def summary(
    exp: Experiment, run: RunRecord, error_initial: float, t_start: float
) -> dict[str, Any]:
    """``summary.json`` of a finished run (``messages_logged`` is the caller's to fill)."""
    cond = run.cond
    cs = cond.object.cs
    ev = task_report(cs, exp.task)  # as the last /bb/task_error has it
    outcome = cond.outcome
    status, reason = _status(run)
    frame = cond.hand.frame if cond.hand is not None else None
    reaches = reach_all(cond.models, frame, cs, memo=run.memo) if frame is not None else {}
    return {
        "name": exp.config.name,
        "config": str(exp.path),
        "status": status,
        "reason": reason,
        "iterations": cond.iterations,
        "object_converged_at": outcome.object_converged_at if outcome else None,
        "wall_s": time.perf_counter() - t_start,
        "conditioning_s": run.phases.conditioning_s,
        "error_initial": error_initial,
        "error_final": ev.error,
        "epsilon_final": cs.epsilon,
        "task_scale_final": _finite_or_none(cs.task_scale(exp.task)),
        "task_error": exp.task.error,
        "rank_final": ev.rank,
        "contacts": _contact_list(exp.models, cs),
        "hand_frame": frame.to_json() if frame is not None else None,
        "arm": arm_report(cond.models, frame),
        "fingers": [
            {
                "name": r.finger,
                "contact": exp.contact_names[i],
                "reachable": r.reachable,
                "joints": _floats(r.joints) if r.reachable else None,
                "index": float(r.index),
            }
            for i, r in sorted(reaches.items())
        ],
        "attention_switches": [s.to_json() for s in run.scheduler.switches],
        "hardware": run.session.summary() if run.session is not None else None,
        "sensed": run.session.sensed_summary() if run.session is not None else None,
        "actuation": _actuation(exp, run),
        "messages_logged": 0,
        "kernels": kernels.backend(),
    }


def _actuation(exp: Experiment, run: RunRecord) -> dict[str, Any] | None:
    cfg = exp.config.actuation
    if cfg is None:
        return None
    final: dict[str, Any] = {}
    keys = ("contacts", "fingers", "equilibrium")
    view = run.board.view("summary", reads=keys)
    for key in keys:
        e = view.entry(key)
        if e is not None:
            final[key] = e.value.model_dump(mode="json")
    done = run.phases.actuation_outcome
    agent = run.phases.actuation  # a run stopped mid-way: where the actuation had got to
    angle = done.angle_deg if done else (agent.angle_deg if agent is not None else None)
    steps = done.steps if done else (agent.steps if agent is not None else None)
    return {
        "motion": cfg.motion,
        "target_deg": cfg.angle_deg if cfg.motion == "rotate" else 0.0,
        "angle_deg": angle,
        "steps": steps,
        "preemptions": run.phases.preemptions,
        "clock": None if agent is None or agent.clock is None else agent.clock.summary(),
        "replacements": [r.to_json() for r in run.phases.replacements],
        "final": final,
    }
