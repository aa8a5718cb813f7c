"""The society's own overhead, and the actuation loop's cost per control cycle.

Blackboard: a write to the moment a reader awaiting ``changed`` on that key runs again (baseline:
an ``asyncio.Event`` set → wait, the bare mechanism underneath). Interrupt: a ``fingers`` write
that leaves the envelope (the real :class:`EnvelopeWatch` sink) to the moment Conditioning holds
the attention while Actuation spins on checkpoints. Actuation cycle: the Equilibrium
Prerogative's LP and the Displacement Prerogative's rates and Newton steps for four fingers, on
the rotate scenario's grasp.
"""

from __future__ import annotations

import asyncio
import statistics
import time
from pathlib import Path

import numpy as np

from benchmarks.common import Figure, ms, timed
from mansoc import experiment
from mansoc.domain.displacement import follow_contact
from mansoc.domain.equilibrium import scaled_wrench
from mansoc.society.agents.actuation import DisplacementPrerogative
from mansoc.society.blackboard import Blackboard
from mansoc.society.envelope import Envelope, EnvelopeWatch
from mansoc.society.scheduler import Preempted, Scheduler
from mansoc.society.state import FingersState, FingerState, PhaseState

__all__ = ["actuation_cycle", "society_overhead"]


def _p99(xs: list[float]) -> float:
    return statistics.quantiles(xs, n=100)[98]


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
            f"{ms(lat)}, p99 {1e3 * _p99(lat):.3g} ms",
            f"asyncio.Event {1e3 * statistics.median(base):.3g} ms",
            f"{statistics.median(lat) / statistics.median(base):.1f}x",
        ),
        Figure(
            "runtime",
            "envelope violation -> Conditioning holds the attention",
            f"{ms(ints)}, p99 {1e3 * _p99(ints):.3g} ms",
            "-",
            "-",
            "median < 1 ms, p99 < 5 ms",
            statistics.median(ints) < 1e-3 and _p99(ints) < 5e-3,
        ),
    ]


def actuation_cycle(root: Path, n: int = 300) -> list[Figure]:
    exp = experiment.load(root / "configs" / "rotate.yaml", progress=False)
    m = exp.models
    assert m.hand is not None
    assert m.hand_frame is not None
    assert exp.config.actuation is not None
    cs = exp.contacts
    reaches = exp.finger_reaches()
    act = exp.config.actuation
    weight = act.mass * np.asarray(act.gravity)
    external = scaled_wrench(weight, np.zeros(3), m.obj.torque_scale)
    frame = m.hand_frame
    fingers = [(c.finger, r.joints) for c, r in zip(exp.config.contacts, reaches, strict=True)]
    targets = []
    for (name, _), p, normal in zip(fingers, cs.frame.p, cs.frame.n, strict=True):
        assert name is not None
        spec = m.hand.model.finger(name)
        targets.append((frame @ spec.mount).inverse().apply(p - m.clearance * normal))

    gain = DisplacementPrerogative.null_gain

    def equilibrium() -> None:
        cs.moved(cs.u, cs.v).equilibrium(external, min_normal=act.min_grip)

    def displacement() -> None:
        for (name, theta), target in zip(fingers, targets, strict=True):
            assert name is not None
            follow_contact(m.hand.model.finger(name).model, theta, target, gain)

    def cycle() -> None:
        equilibrium()
        displacement()

    eq = timed(equilibrium, n)
    disp = timed(displacement, n)
    cyc = timed(cycle, n)
    return [
        Figure("actuation", "Equilibrium Prerogative LP (4 contacts, HiGHS)", ms(eq)),
        Figure("actuation", "Displacement Prerogative (4 fingers)", ms(disp)),
        Figure(
            "actuation",
            "control cycle: equilibrium + displacement",
            f"{ms(cyc)}, p99 {1e3 * _p99(cyc):.3g} ms",
            "1 kHz budget 1 ms",
            f"{statistics.median(cyc) / 1e-3:.1f}x the budget",
            "p99 < 1 ms",
            _p99(cyc) < 1e-3,
        ),
    ]
