"""The paper's kind of picture of a run, from its MCAP file alone.

Top and side views of the object with the contact trajectories, the hand-frame path and the
fingers at the start (light) and the end (dark); the contact trajectories over the surface in
(u, v); and the task error against iteration.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, Rectangle

from mansoc.io.replay import RunLog, read_run, story

__all__ = ["plot_run"]


def _object_outline(log: RunLog) -> tuple[str, float, float | None]:
    import yaml

    text = log.metadata.get("experiment", {}).get("yaml", "")
    try:
        obj = (yaml.safe_load(text) or {}).get("object", {})
    except yaml.YAMLError:
        obj = {}
    return str(obj.get("shape", "cylinder")), float(obj.get("radius", 0.05)), obj.get("length")


def _tracks(log: RunLog) -> dict[str, np.ndarray]:
    tracks: dict[str, list[list[float]]] = {}
    for state in log.values("contacts"):
        for c in state["contacts"]:
            tracks.setdefault(c["name"], []).append([*c["position"], c["u"], c["v"]])
    return {k: np.array(v) for k, v in tracks.items()}


def _draw_fingers(
    ax: Any, fingers: dict[str, Any] | None, dims: tuple[int, int], **kw: Any
) -> None:
    if not fingers:
        return
    for f in fingers["fingers"]:
        if f["points"]:
            pts = np.array(f["points"])
            ax.plot(pts[:, dims[0]], pts[:, dims[1]], "-o", ms=3, **kw)


def plot_run(mcap_path: Path, out: Path) -> Path:
    """Write the figure of the run in ``mcap_path`` to ``out`` (PNG)."""
    log = read_run(mcap_path)
    tracks = _tracks(log)
    if log.values("actuation"):
        fig = plt.figure(figsize=(11, 12))
        grid = fig.add_gridspec(3, 2, height_ratios=[1, 1, 0.7])
        top, side = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])
        surf, err = fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[1, 1])
        _plot_actuation(fig.add_subplot(grid[2, :]), log)
    else:
        fig, axes = plt.subplots(2, 2, figsize=(11, 9))
        (top, side), (surf, err) = axes
    _plot_views(top, side, log, tracks)
    _plot_surface(surf, tracks)
    _plot_errors(err, log)
    name = log.metadata.get("experiment", {}).get("name", mcap_path.stem)
    st = story(log)
    fig.suptitle(f"{name}: {st['status']}")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _plot_views(top: Any, side: Any, log: RunLog, tracks: dict[str, np.ndarray]) -> None:
    """The object, the contacts' tracks, the hand frame's path and the fingers, from above
    and from the side."""
    shape, radius, length = _object_outline(log)
    hand = np.array([h["position"] for h in log.values("hand_frame")]).reshape(-1, 3)
    fingers = log.values("fingers")
    for ax, dims, title in ((top, (0, 1), "top view (x, y)"), (side, (0, 2), "side view (x, z)")):
        if (shape == "cylinder" and dims == (0, 1)) or shape == "sphere":
            ax.add_patch(Circle((0, 0), radius, color="0.8", zorder=0))
        else:
            half = (length or 0.3) / 2
            ax.add_patch(Rectangle((-radius, -half), 2 * radius, 2 * half, color="0.8", zorder=0))
        for name, tr in tracks.items():
            ax.plot(tr[:, dims[0]], tr[:, dims[1]], "-", lw=1.5, label=name)
            ax.plot(tr[0, dims[0]], tr[0, dims[1]], "o", mfc="none", color="k", ms=6)
            ax.plot(tr[-1, dims[0]], tr[-1, dims[1]], "o", color="k", ms=5)
        if len(hand):
            ax.plot(hand[:, dims[0]], hand[:, dims[1]], ":", color="tab:purple", label="hand frame")
            ax.plot(hand[-1, dims[0]], hand[-1, dims[1]], "s", color="tab:purple", ms=5)
        if fingers:
            _draw_fingers(ax, fingers[0], dims, color="0.65", lw=1)
            _draw_fingers(ax, fingers[-1], dims, color="0.15", lw=2)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    top.legend(loc="best", fontsize=8)


def _plot_surface(surf: Any, tracks: dict[str, np.ndarray]) -> None:
    for name, tr in tracks.items():
        surf.plot(np.degrees(tr[:, 3]), tr[:, 4], "-", label=name)
        surf.plot(np.degrees(tr[-1, 3]), tr[-1, 4], "o", color="k", ms=4)
    surf.set_xlabel("u (deg)")
    surf.set_ylabel("v")
    surf.set_title("contact trajectories over the surface")
    surf.grid(alpha=0.3)


def _plot_errors(err: Any, log: RunLog) -> None:
    """The task error per iteration, the object's convergence, and each finger's index."""
    errors = log.values("task_error")
    fingers = log.values("fingers")
    if errors:
        it = [e["iteration"] for e in errors]
        val = [e["error"] for e in errors]
        err.plot(it, val, "-", color="tab:red", label="task error")
        if min(val) > 0 and max(val) / min(val) > 100:
            err.set_yscale("log")
    for p in log.values("phase"):
        if p["phase"] == "comply":
            err.axvline(p["iteration"], color="0.5", ls="--", lw=1)
            err.text(p["iteration"], err.get_ylim()[1], " object converged", fontsize=8, va="top")
    err.set_xlabel("iteration")
    err.set_ylabel("task error Σ|E(T)|²", color="tab:red")
    err.set_title("task error and finger conditioning")
    err.grid(alpha=0.3)
    if fingers:
        idx = err.twinx()
        names = [f["name"] for f in fingers[0]["fingers"]]
        for n in names:
            pts = [
                (s["iteration"], f["index"])
                for s in fingers
                for f in s["fingers"]
                if f["name"] == n
            ]
            idx.plot(*zip(*pts, strict=True), "-", lw=1, label=f"{n} index")
        idx.set_ylabel("weighted index")
        idx.legend(loc="center right", fontsize=8)


def _plot_actuation(ax: Any, log: RunLog) -> None:
    """Actuation: the object's angle and each contact's grip force per step, regrasps marked."""
    steps = [a["step"] for a in log.values("actuation")]
    angles = [a["angle_deg"] for a in log.values("actuation")]
    ax.plot(steps, angles, "-", color="tab:blue", label="object angle (deg)")
    ax.set_xlabel("actuation step")
    ax.set_ylabel("object angle (deg)", color="tab:blue")
    ax.grid(alpha=0.3)
    eqs = log.values("equilibrium")
    if eqs:
        forces = ax.twinx()
        names = [c["name"] for c in eqs[0]["contacts"]]
        for n in names:
            pts = [
                (e["step"], c["normal_force"])
                for e in eqs
                for c in e["contacts"]
                if c["name"] == n and e["feasible"]
            ]
            if pts:
                forces.plot(*zip(*pts, strict=True), "-", lw=1, label=f"{n} grip")
        forces.set_ylabel("normal force (N)")
        forces.legend(loc="upper right", fontsize=8)
    for r in log.values("regrasp"):
        if r["phase"] == "place":
            at = _step_at(log, r)
            ax.axvline(at, color="tab:red", ls=":", lw=1)
            ax.text(
                at,
                ax.get_ylim()[1],
                f" {r['finger']}",
                fontsize=7,
                va="top",
                color="tab:red",
                rotation=90,
            )
    ax.set_title("actuation: object motion, grip forces, finger replacements (dotted)")


def _step_at(log: RunLog, regrasp: dict[str, Any]) -> float:
    """The actuation step at which a regrasp entry was written."""
    t_r = next(m.log_time_ns for m in log.topic("/bb/regrasp") if m.data["value"] == regrasp)
    before = [m.data["value"]["step"] for m in log.topic("/bb/actuation") if m.log_time_ns <= t_r]
    return float(before[-1]) if before else 0.0
