"""Conditioning speed against the paper and scipy.optimize, and the Object Prerogative's scaling.

The Conditioning agent runs alone (:func:`mansoc.experiment.condition`: no journal, warm workspace
cache), with the paper's one-step hand search and with the pattern-move option. The scipy baselines
minimise the same task error over the same free contact sites from the same start (the object's
error alone: they know nothing of the fingers, which only makes their problem easier), evaluated as
the Object Prerogative evaluates it (``conditioning.task_report``: the compiled error where it
applies), so the comparison is of the minimisers; the race is to the error our steepest descent
stalls at on their problem (no reach check, hand held) or the conditioning tolerance, whichever is
larger — the distance error has local minima, and the whole agent, moving the hand, may end lower
than the Object Prerogative alone. They are compared three times: with the Object Prerogative on
their own problem (no reach check); with the Object Prerogative alone as the agent runs it — the
part of the agent that minimises that error, its hand held at the start and every migration checked
for reach; and with the whole agent, whose time also pays for the Hand and Finger Prerogatives
working in between and for the epsilons it reports — reported, not judged against the 3× target
(scipy's problem has none of that work; docs/performance.md "Against scipy"). Scaling: one reach-
unlimited migration step for k contacts on the cylinder, and the fitted exponent of its cost in k.

Every measure of a config runs in rounds (:func:`_rounds`), and each ratio is the median of the
rounds' ratios: measured in blocks, one after the other, the machine's drift between blocks
(±30 % within seconds here) once turned fig9's reach-checked 4.8× into 2.8×.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from benchmarks.common import Figure, ms, timed
from mansoc import experiment
from mansoc.domain.conditioning import migrate, task_report
from mansoc.domain.grasp import ContactSystem, GraspObject
from mansoc.domain.objects import Cylinder
from mansoc.domain.task import Task
from mansoc.society.agents.context import reach_every
from mansoc.society.blackboard import Entry

__all__ = ["conditioning_speed", "object_scaling"]

PAPER_S = {"fig9_two_fingers_3d": 5.4, "fig10_four_fingers": 18.6}  # VAX 11/750 CPU time


def _scipy_time_to(exp: experiment.Experiment, method: str, target: float) -> tuple[float, float]:
    """Seconds until ``method`` first reaches ``target`` (inf if never) and its best error."""
    cs0 = exp.contacts
    free = np.array([not c.fixed for c in exp.config.contacts])
    x0 = np.concatenate([cs0.u[free], cs0.v[free]])
    n = int(free.sum())
    best = [math.inf]
    reached = [math.inf]
    t0 = time.perf_counter()

    def error(x: np.ndarray) -> float:
        u, v = cs0.u.copy(), cs0.v.copy()
        u[free], v[free] = x[:n], x[n:]
        u, v = cs0.obj.surface.clamp(u, v)
        e = task_report(cs0.moved(u, v), exp.task).error  # as the Object Prerogative's
        best[0] = min(best[0], e)
        if e <= target and reached[0] == math.inf:
            reached[0] = time.perf_counter() - t0
        return e

    opts = {"maxiter": 2000} if method == "Nelder-Mead" else {"maxiter": 500}
    minimize(error, x0, method=method, options=opts)
    return reached[0], best[0]


def _agent_time_to(exp: experiment.Experiment, target: float) -> tuple[float, float]:
    """Seconds until the Conditioning agent's task error first reaches ``target`` (inf if
    never) and its total time to convergence."""
    t0 = time.perf_counter()
    reached = [math.inf]

    def seen(entry: Entry) -> None:
        if entry.key == "task_error" and entry.value.error <= target and reached[0] == math.inf:
            reached[0] = time.perf_counter() - t0

    experiment.condition(exp, on_write=seen)
    return reached[0], time.perf_counter() - t0


def _object_time_to(
    exp: experiment.Experiment, target: float, *, reach: bool = True
) -> tuple[float, float]:
    """Seconds until the Object Prerogative alone — the hand held at its starting frame, every
    migration checked for reach (``reach=False``: not, which is scipy's problem) — first
    reaches ``target`` (inf if never), and the best error it reaches."""
    m = exp.models
    moving = tuple(i for i, free in enumerate(m.free) if free)
    frame = m.hand_frame
    cs = exp.contacts
    t0 = time.perf_counter()
    error = task_report(cs, m.task).error  # as the Object Prerogative's

    def reaches(candidate: ContactSystem) -> bool:
        return frame is None or reach_every(m, frame, candidate, moving)

    for _ in range(m.max_iterations):
        if error <= target:
            return time.perf_counter() - t0, error
        step = migrate(
            cs,
            m.task,
            m.free,
            max_step=m.object_step,
            accept=reaches if reach else None,
            descent=m.object_descent,
        )
        if not step.improved:
            break
        cs, error = step.contacts, step.error
    return (time.perf_counter() - t0 if error <= target else math.inf), error


def _with_pattern_moves(exp: experiment.Experiment) -> experiment.Experiment:
    cond = exp.config.conditioning.model_copy(update={"hand_pattern_moves": True})
    config = exp.config.model_copy(update={"conditioning": cond})
    models = dataclasses.replace(exp.models, hand_pattern_moves=True)
    return dataclasses.replace(exp, config=config, models=models)


def _ratio(scipy_s: list[float], ours_s: list[float]) -> float:
    """The median of the rounds' ratios scipy / ours (each round ran both back to back, so the
    machine's drift cancels within it); inf where ours reached the target and scipy did not."""
    return statistics.median(a / b for a, b in zip(scipy_s, ours_s, strict=True))


def _versus(
    label: str,
    scipy_times: list[float],
    ours_times: list[float],
    method: str,
    name: str,
    target: float,
    *,
    judged: bool = True,
) -> Figure:
    """scipy's time against ours, round by round; ``judged``: against the 3× target (the whole
    agent is reported only: its time also pays for work scipy's problem does not have)."""
    ours = statistics.median(ours_times)
    if not math.isfinite(ours):
        return Figure(
            "conditioning",
            f"{name}: scipy {method} to error <= {target:.2g}",
            ms(scipy_times),
            f"{label}: not reached",
            "scipy only",
            "- (reported: not scipy's problem)" if not judged else "ours >= 3x faster",
            None if not judged else False,
        )
    ratio = _ratio(scipy_times, ours_times)
    return Figure(
        "conditioning",
        f"{name}: scipy {method} to error <= {target:.2g}",
        ms(scipy_times),
        f"{label} {1e3 * ours:.3g} ms" if math.isfinite(ours) else f"{label}: not reached",
        (f"ours {ratio:.1f}x faster" if ratio >= 1 else f"scipy {1 / ratio:.1f}x faster")
        + f" (median of {len(ours_times)} rounds)",
        "ours >= 3x faster" if judged else "- (reported: not scipy's problem)",
        ratio >= 3 if judged else None,
    )


_INNER = 3


def _object_final(exp: experiment.Experiment) -> float:
    """The error the Object Prerogative alone, with no reach check, stalls at: scipy's problem
    solved by our descent, the error the minimisers race to."""
    _, error = _object_time_to(exp, -1.0, reach=False)
    return error


def _rounds(
    exp: experiment.Experiment, target: float, repeats: int, object_target: float | None = None
) -> dict[str, list[tuple[float, float]]]:
    """Every measure of one config, round by round (``repeats`` rounds, the order turning
    each round), so that ratios are taken within rounds and the machine's drift cancels. In a
    round each measure runs ``_INNER`` times back to back and keeps its median run: after the
    others' work the first run is cold, which costs the short ones most."""
    patterned = _with_pattern_moves(exp)
    experiment.condition(patterned)  # warm
    obj = target if object_target is None else object_target
    measures: dict[str, Callable[[], tuple[float, float]]] = {
        "agent": lambda: _agent_time_to(exp, target),
        "pattern": lambda: _agent_time_to(patterned, target),
        "alone": lambda: _object_time_to(exp, obj),
        "free": lambda: _object_time_to(exp, obj, reach=False),
        "L-BFGS-B": lambda: _scipy_time_to(exp, "L-BFGS-B", obj),
        "Nelder-Mead": lambda: _scipy_time_to(exp, "Nelder-Mead", obj),
    }
    runs: dict[str, list[tuple[float, float]]] = {key: [] for key in measures}
    keys = list(measures)
    for k in range(repeats):
        for key in keys[k % len(keys) :] + keys[: k % len(keys)]:
            tries = sorted((measures[key]() for _ in range(_INNER)), key=lambda r: r[0])
            runs[key].append(tries[_INNER // 2])
    return runs


def conditioning_speed(root: Path, repeats: int = 15) -> list[Figure]:
    out: list[Figure] = []
    for name, paper in PAPER_S.items():
        exp = experiment.load(root / "configs" / f"{name}.yaml", progress=False)
        outcome, cs = experiment.condition(exp)  # warm-up (and the workspace cache)
        pattern_iterations = experiment.condition(_with_pattern_moves(exp))[0].iterations
        final = cs.evaluate(exp.task).error
        target = max(final, exp.config.conditioning.tolerance)
        # The minimisers race our descent on scipy's problem to where that descent stalls.
        obj_target = max(_object_final(exp) * (1 + 1e-9), exp.config.conditioning.tolerance)
        fig10 = name == "fig10_four_fingers"
        runs = _rounds(exp, target, repeats, obj_target)
        total = [whole for _, whole in runs["agent"]]
        med = statistics.median(total)
        out.append(
            Figure(
                "conditioning",
                f"{name}: Conditioning agent to convergence ({outcome.iterations} iterations, "
                f"error {final:.2g})",
                ms(total),
                f"paper {paper} s (VAX 11/750)",
                f"{paper / med:.0f}x faster",
                "< 50 ms median" if fig10 else "-",
                med < 0.05 if fig10 else None,
            )
        )
        pattern = [whole for _, whole in runs["pattern"]]
        out.append(
            Figure(
                "conditioning",
                f"{name}: the same with hand_pattern_moves ({pattern_iterations} iterations)",
                ms(pattern),
                "the paper's one-step search above",
                f"{_ratio(total, pattern):.2f}x",
                "< 50 ms median" if fig10 else "-",
                statistics.median(pattern) < 0.05 if fig10 else None,
            )
        )
        to_target = [t for t, _ in runs["agent"]]
        alone = [t for t, _ in runs["alone"]]
        free = [t for t, _ in runs["free"]]
        out.append(
            Figure(
                "conditioning",
                f"{name}: Conditioning agent to error <= {target:.2g} (object, hand and finger "
                "prerogatives)",
                ms(to_target),
            )
        )
        out.append(
            Figure(
                "conditioning",
                f"{name}: Object Prerogative alone to error <= {obj_target:.2g} (hand held, "
                "reach checked)",
                ms(alone) if math.isfinite(statistics.median(alone)) else "not reached",
            )
        )
        out.append(
            Figure(
                "conditioning",
                f"{name}: Object Prerogative alone to error <= {obj_target:.2g}, no reach "
                "check (scipy's problem)",
                ms(free) if math.isfinite(statistics.median(free)) else "not reached",
            )
        )
        for method in ("L-BFGS-B", "Nelder-Mead"):
            times = [t for t, _ in runs[method]]
            best = min(b for _, b in runs[method])
            if not math.isfinite(statistics.median(times)):
                out.append(
                    Figure(
                        "conditioning",
                        f"{name}: scipy {method} to error <= {obj_target:.2g}",
                        f"not reached (best {best:.3g})",
                        "-",
                        "ours only",
                        "ours >= 3x faster",
                        True,
                    )
                )
                continue
            out.append(
                _versus("Object Prerogative, no reach check", times, free, method, name, obj_target)
            )
            # Reach-checked, the hand held, the descent solves a constrained problem scipy's
            # is not (fig10's fingers do not reach the unconstrained optimum): reported.
            out.append(
                _versus(
                    "Object Prerogative alone, reach checked",
                    times,
                    alone,
                    method,
                    name,
                    obj_target,
                    judged=False,
                )
            )
            out.append(
                _versus(
                    f"whole Conditioning agent (to its final {target:.2g})",
                    times,
                    to_target,
                    method,
                    name,
                    obj_target,
                    judged=False,
                )
            )
    return out


def object_scaling(repeats: int = 30) -> list[Figure]:
    obj = GraspObject.with_friction(Cylinder(0.0508), 0.5)
    task = Task.uniform(1.0)
    rng = np.random.default_rng(7)
    ks = [2, 4, 8, 16, 32]
    meds = []
    for k in ks:
        cs = obj.contacts(rng.uniform(-math.pi, math.pi, k), rng.uniform(-0.05, 0.05, k))
        free = [True] * k
        times = timed(lambda c=cs, f=free: migrate(c, task, f, max_step=0.01), repeats)
        meds.append(statistics.median(times))
    slope = float(np.polyfit(np.log(ks), np.log(meds), 1)[0])
    rows = ", ".join(f"{k}: {1e3 * t:.2f} ms" for k, t in zip(ks, meds, strict=True))
    return [
        Figure(
            "scaling",
            f"Object Prerogative iteration, k contacts ({rows})",
            f"exponent {slope:.2f}",
            "k = 2",
            f"{meds[-1] / meds[0]:.1f}x for 16x the contacts",
            "exponent <= 1",
            slope <= 1.0,
        )
    ]
