"""The MuJoCo hand: how much faster than real time it can step with four fingers in contact.

hold's planned grasp is set up in the scene (:class:`~mansoc.io.proxies.sim.world.SimWorld`),
the fixture released, and the scene stepped flat out (the proxy's thread paces it to real time;
here it is not paced): simulated seconds per wall second, the real-time factor, against the
target of 2× from issue 17. The baseline is the same scene's bare ``mj_step`` without the
controllers and sensing, in the same run: what the Python control law costs.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from benchmarks.common import Figure, spread

__all__ = ["realtime_factor"]

SIM_S = 2.0


def _hold_scene(root: Path) -> object:
    from mansoc import experiment
    from mansoc.domain.geometry import Transform
    from mansoc.io.proxies.sim.mjcf import SimObject
    from mansoc.io.proxies.sim.world import SimTarget, SimWorld
    from mansoc.io.replay import read_run

    exp = experiment.load(root / "configs" / "hold.yaml", progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        r = experiment.run(exp, Path(tmp), experiment.RunOptions(hardware="none", figure=False))
        eq = read_run(r.mcap).last("equilibrium")
    assert eq is not None
    s = r.summary
    hand = exp.models.hand
    assert hand is not None
    t_o_h = Transform.from_quaternion(
        s["hand_frame"]["quaternion_xyzw"], s["hand_frame"]["position"]
    )
    postures = {f["name"]: np.array(f["joints"]) for f in s["fingers"]}
    world = SimWorld(hand.model, SimObject("cylinder", 0.0508), t_o_h, postures=postures)
    forces = {c["name"]: np.array(c["force"]) for c in eq["contacts"]}
    for c in s["contacts"]:
        spec = hand.model.finger(c["finger"])
        q = postures[c["finger"]]
        site = t_o_h.apply(spec.mount.apply(spec.model.fk(q)))
        distal = t_o_h.rotation @ spec.mount.apply_vector(spec.model.distal_direction(q))
        target = SimTarget(
            site=site, stiffness=200 * np.eye(3), force=forces[c["name"]], distal=distal
        )
        world.command(c["finger"], target)
    world.advance(300)
    world.release()
    return world


def realtime_factor(root: Path) -> list[Figure]:
    world = _hold_scene(root)
    steps = int(SIM_S / float(world.model.opt.timestep))  # type: ignore[attr-defined]
    full, bare = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        world.advance(steps)  # type: ignore[attr-defined]
        full.append(SIM_S / (time.perf_counter() - t0))
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(world.model, world.data)  # type: ignore[attr-defined]
        bare.append(SIM_S / (time.perf_counter() - t0))
    rtf, base = statistics.median(full), statistics.median(bare)
    return [
        Figure(
            "simulation",
            "MuJoCo hand, 4 fingers in contact: real-time factor",
            f"{rtf:.2f}x (IQR {spread(full):.2g})",
            f"bare mj_step {base:.1f}x",
            f"{rtf / base:.3f}",
            "≥ 2x real time",
            rtf >= 2.0,
        )
    ]
