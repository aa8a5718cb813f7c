"""The society's own overhead, and the actuation loop's cost per control cycle.

Blackboard: a write to the moment a reader awaiting ``changed`` on that key runs again (baseline:
an ``asyncio.Event`` set → wait, the bare mechanism underneath). Interrupt: a ``fingers`` write
that leaves the envelope (the real :class:`EnvelopeWatch` sink) to the moment Conditioning holds
the attention while Actuation spins on checkpoints. Actuation cycle: the Equilibrium
Prerogative's LP (warm-started, as the loop runs it, against a fresh solve) and the Displacement
Prerogative's rates and Newton steps for four fingers, on the rotate scenario's grasp with the
load turning a step each cycle.
"""

from __future__ import annotations

import asyncio
import itertools
import math
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from benchmarks.common import Figure, ms, p99, timed
from mansoc import experiment
from mansoc.domain.displacement import follow_contacts
from mansoc.domain.equilibrium import GripProgram, GripSolver, scaled_wrench
from mansoc.domain.geometry import Transform
from mansoc.io.replay import read_run
from mansoc.society.agents.actuation import DisplacementPrerogative, gravity_at
from mansoc.society.blackboard import Blackboard
from mansoc.society.envelope import Envelope, EnvelopeWatch
from mansoc.society.scheduler import Preempted, Scheduler
from mansoc.society.state import FingersState, FingerState, PhaseState

__all__ = ["actuation_cycle", "actuation_in_society", "society_overhead"]


async def _wakeups(n: int) -> tuple[list[float], list[float]]:
    board = Blackboard()
    board.define("phase", PhaseState)
    writer = board.view("w", writes={"phase"})
    reader = board.view("r", reads={"phase"})
    lat: list[float] = []
    for i in range(n):
        stamp: list[float] = []

        async def wait(s: list[float] = stamp) -> None:
            await reader.changed(["phase"])
            lat.append(time.perf_counter() - s[0])
            reader.read("phase")  # seen: the next wait is for the next write

        task = asyncio.create_task(wait())
        await asyncio.sleep(0)
        stamp.append(time.perf_counter())
        writer.write("phase", PhaseState(iteration=i, phase="object", reason=""))
        await task
    base: list[float] = []
    for _ in range(n):
        ev = asyncio.Event()
        t: list[float] = []

        async def bare(e: asyncio.Event = ev, s: list[float] = t) -> None:
            await e.wait()
            base.append(time.perf_counter() - s[0])

        task = asyncio.create_task(bare())
        await asyncio.sleep(0)
        t.append(time.perf_counter())
        ev.set()
        await task
    return lat, base


async def _interrupts(n: int) -> list[float]:
    out: list[float] = []
    bad = FingersState(
        iteration=0,
        fingers=[
            FingerState(
                name="index",
                contact="c",
                reachable=True,
                joints=None,
                index=1e-6,
                tip=None,
                points=None,
            )
        ],
    )
    for _ in range(n):
        board = Blackboard()
        board.define("fingers", FingersState)
        scheduler = Scheduler()
        board.add_sink(EnvelopeWatch(Envelope(), scheduler))
        view = board.view("displacement", writes={"fingers"})
        t0: list[float] = []

        async def actuation(s: Scheduler = scheduler) -> None:
            try:
                while True:
                    await s.checkpoint("actuation")
            except Preempted:
                pass

        async def conditioning(s: Scheduler = scheduler, t: list[float] = t0) -> None:
            await s.attention("conditioning")
            out.append(time.perf_counter() - t[0])

        scheduler.grant("actuation", "bench")
        tasks = [asyncio.create_task(actuation()), asyncio.create_task(conditioning())]
        await asyncio.sleep(0)
        t0.append(time.perf_counter())
        view.write("fingers", bad)
        await asyncio.gather(*tasks)
    return out


def society_overhead(n: int = 2000) -> list[Figure]:
    lat, base = asyncio.run(_wakeups(n))
    ints = asyncio.run(_interrupts(n // 4))
    return [
        Figure(
            "runtime",
            "blackboard write -> waiting reader wakes",
            f"{ms(lat)}, p99 {1e3 * p99(lat):.3g} ms",
            f"asyncio.Event {1e3 * statistics.median(base):.3g} ms",
            f"{statistics.median(lat) / statistics.median(base):.1f}x",
        ),
        Figure(
            "runtime",
            "envelope violation -> Conditioning holds the attention",
            f"{ms(ints)}, p99 {1e3 * p99(ints):.3g} ms",
            "-",
            "-",
            "median < 1 ms, p99 < 5 ms",
            statistics.median(ints) < 1e-3 and p99(ints) < 5e-3,
        ),
    ]


def actuation_cycle(root: Path, n: int = 300) -> list[Figure]:
    """Control cycles on the rotate scenario's grasp while the load turns by ``step_deg`` a
    cycle, as in the loop: the warm-started grip LP (baseline: a fresh ``linprog`` solve of the
    same program each cycle) and the four fingers' step, batched by kinematics."""
    exp = experiment.load(root / "configs" / "rotate.yaml", progress=False)
    m = exp.models
    assert m.hand is not None
    assert m.hand_frame is not None
    assert exp.config.actuation is not None
    cs = exp.contacts
    reaches = exp.finger_reaches()
    act = exp.config.actuation
    weight = act.mass * np.asarray(act.gravity)
    loads = [
        scaled_wrench(
            gravity_at(weight, math.radians(i * act.step_deg)), np.zeros(3), m.obj.torque_scale
        )
        for i in range(n)
    ]
    names = [c.finger for c in exp.config.contacts]
    model = m.hand.model.finger(names[0] or "").model
    assert len({m.hand.workspaces[f or ""].key for f in names}) == 1  # one batch
    mounts = [m.hand.model.finger(f or "").mount for f in names]
    sites = cs.frame.p - m.clearance * cs.frame.n
    # Each cycle the hand frame turns by −step about the object's axis: the contacts move in
    # the finger frames and each finger follows from where the last cycle left it, over the
    # first ``span`` steps (before rotate's first regrasp), again and again.
    span = 15
    turned = [
        Transform.from_rotation(Rotation.from_rotvec([0, 0, -math.radians(i * act.step_deg)]))
        @ m.hand_frame
        for i in range(span)
    ]
    targets = [
        np.array(
            [(f @ mount).inverse().apply(site) for mount, site in zip(mounts, sites, strict=True)]
        )
        for f in turned
    ]
    state = {"joints": np.array([r.joints for r in reaches]), "cycle": 0}
    program = GripProgram.build(
        cs.wrenches, cs.obj.contact_model.forces(cs.frame), cs.frame.n, act.min_grip
    )
    grip = GripSolver(program)
    gain = DisplacementPrerogative.null_gain
    turn = iter(range(10**9))

    def equilibrium() -> None:
        grip.solve(loads[next(turn) % n])

    def cold() -> None:
        cs.equilibrium(loads[next(turn) % n], min_normal=act.min_grip)

    def displacement() -> None:
        i = int(state["cycle"])
        if i % span == 0:
            state["joints"] = np.array([r.joints for r in reaches])
        joints, residual = follow_contacts(model, state["joints"], targets[i % span], gain)
        assert float(residual.max()) < 1e-6  # every finger stays on its contact
        model.weighted_index(joints)
        model.joint_limit_weight(joints)
        state["joints"], state["cycle"] = joints, i + 1

    def cycle() -> None:
        equilibrium()
        displacement()

    for i in range(0, n, 7):  # the warm path finds the same optimum as the one-shot solve
        assert (
            abs(
                grip.solve(loads[i]).max_intensity
                - cs.equilibrium(loads[i], min_normal=act.min_grip).max_intensity
            )
            < 1e-7
        )
    base = timed(cold, n)
    eq = timed(equilibrium, n)
    disp = timed(displacement, n)
    cyc = timed(cycle, n)
    return [
        Figure(
            "actuation",
            "Equilibrium Prerogative LP (4 contacts, HiGHS warm start, "
            f"load turning {act.step_deg:g}° a cycle)",
            f"{ms(eq)}, p99 {1e3 * p99(eq):.3g} ms",
            f"fresh linprog solve {ms(base)}",
            f"{statistics.median(base) / statistics.median(eq):.0f}x faster",
        ),
        Figure("actuation", "Displacement Prerogative (4 fingers, one batch)", ms(disp)),
        Figure(
            "actuation",
            "control cycle: equilibrium + displacement",
            f"{ms(cyc)}, p99 {1e3 * p99(cyc):.3g} ms",
            "1 kHz budget 1 ms",
            f"{statistics.median(cyc) / 1e-3:.2f}x the budget",
            "p99 < 1 ms",
            p99(cyc) < 1e-3,
        ),
    ]


def _hold_run(
    root: Path,
    steps: int,
    rate_hz: float | None = None,
    proxy_nice: int = 0,
    realtime_priority: int | None = None,
    **hardware: str,
) -> tuple[list[float], dict[str, Any]]:
    """``hold`` for ``steps`` control steps, run as a run does (``hardware``: the config's
    ``hardware`` and ``simulation``; none by default; ``rate_hz``: the loop paced so, at
    ``realtime_priority`` if given): the periods between ``/bb/actuation`` entries, from the
    MCAP file, and the summary."""
    cfg = yaml.safe_load((root / "configs" / "hold.yaml").read_text())
    cfg["actuation"]["steps"] = steps
    cfg["actuation"]["rate_hz"] = rate_hz
    cfg["actuation"]["realtime_priority"] = realtime_priority
    cfg.update(hardware)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "hold.yaml"
        path.write_text(yaml.safe_dump(cfg))
        exp = experiment.load(path, progress=False)
        options = experiment.RunOptions(figure=False, proxy_nice=proxy_nice)
        result = experiment.run(exp, Path(tmp) / "run", options)
        assert result.summary["status"] == "completed", result.summary.get("reason")
        stamps = [
            m.log_time_ns for m in read_run(Path(tmp) / "run" / "run.mcap").topic("/bb/actuation")
        ]
    return [(b - a) / 1e9 for a, b in itertools.pairwise(stamps)], result.summary


def _priority_said(asked: int | None, clock: dict[str, Any]) -> str:
    """What a paced row says of the loop's real-time priority."""
    if asked is None:
        return ""
    if clock["realtime_priority"] is None:
        return f"; real-time priority {asked} asked, refused here"
    return f"; the loop at real-time priority {asked} (actuation.realtime_priority)"


def _hold_periods(root: Path, steps: int, **hardware: str) -> list[float]:
    """:func:`_hold_run`'s periods, the loop unpaced."""
    return _hold_run(root, steps, **hardware)[0]


def actuation_in_society(root: Path, steps: int = 1000) -> list[Figure]:
    """The whole loop as a run has it: ``hold`` for ``steps`` control steps in the society — the
    Actuation agent, both prerogatives on the blackboard, the envelope watch and the journal
    writing every entry to MCAP — timed from the log: the period between ``/bb/actuation``
    entries."""
    periods = _hold_periods(root, steps)
    return [
        Figure(
            "actuation",
            f"the loop in the society: hold, {steps} steps, journal on (period between steps)",
            f"{ms(periods)}, p99 {1e3 * p99(periods):.3g} ms",
            "the control cycle's math above",
            f"{1 / statistics.median(periods):.0f} steps/s",
        )
    ]


def actuation_on_mujoco(root: Path, steps: int = 2000) -> list[Figure]:
    """hold's loop against the MuJoCo hand proxy (embedded, real processes): the society as
    above, its grips and sites sent to the simulated hand every fifth step (``track_every``)
    while the hand's 500 Hz sensed state streams in and is journalled — the period between
    ``/bb/actuation`` entries, against the 1 kHz budget; then the same hold as a control loop
    at 1 kHz (``actuation.rate_hz``): the mean rate it kept, as a share of its clock's, with
    the proxies at the run's priority (the default), below it (``--proxy-nice 10``), and with
    the loop at real-time priority (``actuation.realtime_priority: 10``, where permitted)."""
    periods = _hold_periods(root, steps, hardware="embedded", simulation="mujoco")
    rate = 1 / statistics.median(periods)
    kept_rows = []
    for nice, priority in ((0, None), (10, None), (0, 10)):
        paced, summary = _hold_run(
            root,
            steps,
            rate_hz=1000.0,
            proxy_nice=nice,
            realtime_priority=priority,
            hardware="embedded",
            simulation="mujoco",
        )
        kept = (len(paced) / sum(paced)) / 1000.0  # the mean rate, as a share of the clock's
        clock = summary["actuation"]["clock"]
        kept_rows.append(
            Figure(
                "actuation",
                f"the same loop paced at 1 kHz (actuation.rate_hz), {steps} steps: its mean rate"
                + (f"; the proxies at nice {nice} (--proxy-nice)" if nice else "")
                + _priority_said(priority, clock),
                f"{1e3 * kept:.0f} steps/s, p99 period {1e3 * p99(paced):.3g} ms",
                "the clock's 1000 steps/s",
                f"{kept:.3f}; {clock['late_steps']} late, {clock['restarts']} restarts;"
                f" the loop thread's CPU {clock['loop_cpu_ms']:.3g} ms a period",
                "≥ 0.99",
                kept >= 0.99,
            )
        )
    return [
        Figure(
            "actuation",
            f"hold's loop against the MuJoCo hand proxy, {steps} steps (period between steps)",
            f"{ms(periods)}, p99 {1e3 * p99(periods):.3g} ms",
            "the loop without hardware above",
            f"{rate:.0f} steps/s",
            "≥ 1000 steps/s",
            rate >= 1000.0,
        ),
        *kept_rows,
    ]
