"""The paper's kind of picture of a run, from its MCAP file alone.

Top and side views of the object with the contact trajectories, the hand-frame path and the
fingers at the start (light) and the end (dark); the contact trajectories over the surface in
(u, v); the task error with each finger's weighted index; and, for a run that actuates, the
object's angle and the grip forces — with a simulated hand, also the object's turn about its
axis as the hand sensed it (``data:sensed_angle``, dashed), beside the angle as planned.

What a reader can trust:

- The title is the run's status as its summary says it (``cut short`` when the file has none).
- A run that only conditions is drawn against the conditioning iteration. A run that goes on
  (actuation, finger replacements) is drawn against the time since the run started, with its
  phases — start-up, conditioning, execution, actuation, each finger replacement — as shaded
  spans (artists with ``gid`` ``phase:<name>``) shared by every panel on that axis, and every
  data line cut at the phase boundaries, so no line runs from one phase into another (an
  actuation step count does not restart a conditioning line). Data lines carry ``gid``
  ``data:<quantity>``.
- Every axis is labelled with its unit; every quantity has its own colour (a finger's contact,
  track, index and grip share the finger's), and the legend names every marker.
- An axis whose data only vary by round-off is drawn flat over a span a reader can see, never
  zoomed onto 1e-18 noise; no axis uses an offset.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon, Rectangle

from mansoc.io.replay import RunLog, read_run
from mansoc.io.sensed import SensedObject

__all__ = ["Phase", "draw_run", "mesh_outlines", "phases", "plot_run"]

FINGER_COLOURS = {
    "index": "tab:blue",
    "middle": "tab:orange",
    "ring": "tab:green",
    "thumb": "tab:brown",
}
# Symmetric grasps give two fingers the same curve: a dash keeps the one beneath visible.
FINGER_STYLES = {"ring": "--", "thumb": "-."}
_OTHER_COLOURS = ("tab:cyan", "tab:olive", "tab:pink", "tab:gray", "tab:blue", "tab:orange")
ERROR_COLOUR = "black"
HAND_COLOUR = "tab:purple"
PHASE_COLOURS = {
    "start-up": "0.92",
    "conditioning": "#dbe9f6",
    "execution": "#fde7c8",
    "actuation": "#dcf0d5",
    "regrasp": "#f6d5d5",
    "halt": "#e5e5e5",
}
# Writers whose states belong to the conditioning (the actuation's count control steps).
_CONDITIONING = frozenset({"conditioning", "object", "hand", "finger"})
_GREY = ("tab:gray", "-")
Looks = dict[str, tuple[str, str]]  # name → (colour, line style)
_MIN_SPAN_V = 0.01  # m: the least v span drawn (a contact at v = 0 ± 1e-18 is at v = 0)
_MIN_SPAN_U = 10.0  # deg
_MIN_SPAN_ERROR = 1e-3  # N²: a task error is met at the conditioning tolerance, 1e-9


@dataclass(frozen=True)
class Phase:
    """One phase of a run on the time axis (seconds since the run's first message)."""

    name: str  # start-up, conditioning, execution, actuation, regrasp, halt
    label: str
    t0: float
    t1: float


def phases(log: RunLog) -> list[Phase]:
    """The run's phases, contiguous from its first message to its last: each attention switch
    to an agent starts one, named after it (a conditioning after the actuation began is a
    finger replacement); a switch to nobody ends none (the gap belongs to the phase before)."""
    if not log.messages:
        return []
    t_first = log.messages[0].log_time_ns

    def since(ns: int) -> float:
        return (ns - t_first) / 1e9

    t_end = since(log.messages[-1].log_time_ns)
    places = [
        (since(m.log_time_ns), m.data["value"]["finger"])
        for m in log.topic("/bb/regrasp")
        if m.data["value"].get("phase") == "place"
    ]
    starts: list[tuple[float, str]] = [(0.0, "start-up")]
    acted = False
    for m in log.topic("/attention"):
        to = m.data.get("to")
        if to is None:
            continue
        acted = acted or to == "actuation"
        name = "regrasp" if to == "conditioning" and acted else str(to)
        starts.append((since(m.log_time_ns), name))
    out: list[Phase] = []
    for i, (t0, name) in enumerate(starts):
        t1 = starts[i + 1][0] if i + 1 < len(starts) else t_end
        if t1 <= t0:
            continue
        label = name
        if name == "regrasp":
            replaced = [f for t, f in places if t0 <= t <= t1]
            label = "replacing " + ", ".join(replaced) if replaced else "reconditioning"
        out.append(Phase(name, label, t0, t1))
    return out


def _status(log: RunLog) -> str:
    summary = log.last_topic("/summary")
    if summary is None:
        return "cut short (no summary)"
    return str(summary.get("status", "?"))


def mesh_outlines(vertices: np.ndarray) -> dict[str, str]:
    """A mesh's outline in the top and side views, for the run's metadata (the figure has no
    mesh file to read): the convex hulls of its vertices projected onto the xy and xz planes,
    as JSON lists of points (m, object frame)."""
    import json

    from scipy.spatial import ConvexHull

    v = np.asarray(vertices, dtype=float)
    out = {"shape": "mesh"}
    for view, dims in (("top", [0, 1]), ("side", [0, 2])):
        flat = v[:, dims]
        hull = ConvexHull(flat)
        out[view] = json.dumps(np.round(flat[hull.vertices], 6).tolist())
    return out


def _mesh_outline(log: RunLog, view: str) -> np.ndarray | None:
    import json

    text = log.metadata.get("object", {}).get(view)
    return None if text is None else np.asarray(json.loads(text), dtype=float)


def _object_outline(log: RunLog) -> tuple[str, float, float | None]:
    import yaml

    text = log.metadata.get("experiment", {}).get("yaml", "")
    try:
        obj = (yaml.safe_load(text) or {}).get("object", {})
    except yaml.YAMLError:
        obj = {}
    return str(obj.get("shape", "cylinder")), float(obj.get("radius", 0.05)), obj.get("length")


def _colours(log: RunLog) -> Looks:
    """A colour and line style per finger and per contact (a contact takes its finger's)."""
    looks = {f: (c, FINGER_STYLES.get(f, "-")) for f, c in FINGER_COLOURS.items()}
    others = iter(_OTHER_COLOURS)
    for state in log.values("contacts")[:1]:
        for c in state["contacts"]:
            finger = c.get("finger")
            if finger is not None:
                looks.setdefault(finger, (next(others, "tab:gray"), "-"))
                looks[c["name"]] = looks[finger]
            else:
                looks[c["name"]] = (next(others, "tab:gray"), "-")
    return looks


def _look(colours: Looks, name: str) -> dict[str, str]:
    colour, style = colours.get(name, _GREY)
    return {"color": colour, "ls": style}


def _tracks(log: RunLog) -> dict[str, np.ndarray]:
    tracks: dict[str, list[list[float]]] = {}
    for state in log.values("contacts"):
        for c in state["contacts"]:
            tracks.setdefault(c["name"], []).append([*c["position"], c["u"], c["v"]])
    return {k: np.array(v) for k, v in tracks.items()}


def _at_least(ax: Any, axis: str, values: Iterable[float], span: float) -> None:
    """Limits of at least ``span`` around the data: round-off drawn flat."""
    vals = [v for v in values if math.isfinite(v)]
    if not vals:
        return
    lo, hi = min(vals), max(vals)
    if hi - lo >= span:
        return
    mid = 0.5 * (lo + hi)
    if abs(mid) < 0.5 * span * 1e-6:
        mid = 0.0
    (ax.set_ylim if axis == "y" else ax.set_xlim)(mid - span / 2, mid + span / 2)


def _flat_span(values: Sequence[float]) -> float:
    """The least span to draw ``values`` with: 5 % of their size, so that round-off is flat."""
    finite = [abs(v) for v in values if math.isfinite(v)]
    return max(0.05 * max(finite, default=0.0), 1e-12)


def _no_offsets(ax: Any) -> None:
    for axis in (ax.xaxis, ax.yaxis):
        formatter = axis.get_major_formatter()
        if hasattr(formatter, "set_useOffset"):
            formatter.set_useOffset(False)


def draw_run(log: RunLog, name: str = "run") -> Figure:
    """The figure of a run (see the module doc)."""
    timeline = phases(log) if log.values("actuation") else None
    colours = _colours(log)
    tracks = _tracks(log)
    if timeline is not None:
        fig = plt.figure(figsize=(12, 13), layout="constrained")
        grid = fig.add_gridspec(3, 2, height_ratios=[1, 1, 0.8])
        top, side = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])
        surf = fig.add_subplot(grid[1, 0])
        err = fig.add_subplot(grid[1, 1])
        act = fig.add_subplot(grid[2, :], sharex=err)
    else:
        fig, axes = plt.subplots(2, 2, figsize=(12, 9.5), layout="constrained")
        (top, side), (surf, err) = axes
        act = None
    _plot_views(top, side, log, tracks, colours)
    _plot_surface(surf, tracks, colours, mesh=_object_outline(log)[0] == "mesh")
    if timeline is None:
        _plot_conditioning(err, log, colours)
    else:
        _plot_timeline(err, log, colours, timeline)
        assert act is not None
        _plot_actuation(act, log, colours, timeline)
    for ax in fig.axes:
        _no_offsets(ax)
    fig.suptitle(f"{name}: {_status(log)}", fontsize=13)
    return fig


def plot_run(mcap_path: Path, out: Path) -> Path:
    """Write the figure of the run in ``mcap_path`` to ``out`` (PNG)."""
    log = read_run(mcap_path)
    name = log.metadata.get("experiment", {}).get("name", mcap_path.stem)
    fig = draw_run(log, name)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _plot_views(
    top: Any,
    side: Any,
    log: RunLog,
    tracks: dict[str, np.ndarray],
    colours: Looks,
) -> None:
    """The object, the contacts' tracks, the hand frame's path and the fingers, from above
    and from the side."""
    shape, radius, length = _object_outline(log)
    hand = np.array([h["position"] for h in log.values("hand_frame")]).reshape(-1, 3)
    fingers = log.values("fingers")
    views = ((top, (0, 1), "top view", "y (m)"), (side, (0, 2), "side view", "z (m)"))
    for ax, dims, title, ylabel in views:
        outline = _mesh_outline(log, "top" if dims == (0, 1) else "side")
        if shape == "mesh":
            if outline is not None:  # the hull of the mesh's projection
                ax.add_patch(Polygon(outline, closed=True, color="0.85", zorder=0))
        elif (shape == "cylinder" and dims == (0, 1)) or shape == "sphere":
            ax.add_patch(Circle((0, 0), radius, color="0.85", zorder=0))
        else:
            half = (length or 0.3) / 2
            ax.add_patch(Rectangle((-radius, -half), 2 * radius, 2 * half, color="0.85", zorder=0))
        for cname, tr in tracks.items():
            c = colours.get(cname, _GREY)[0]
            ax.plot(tr[:, dims[0]], tr[:, dims[1]], "-", lw=1.5, color=c, gid=f"data:{cname}")
            ax.plot(tr[0, dims[0]], tr[0, dims[1]], "o", mfc="none", mec=c, ms=7)
            ax.plot(tr[-1, dims[0]], tr[-1, dims[1]], "o", color=c, ms=5)
        if len(hand):
            ax.plot(hand[:, dims[0]], hand[:, dims[1]], ":", color=HAND_COLOUR, gid="data:hand")
            ax.plot(hand[-1, dims[0]], hand[-1, dims[1]], "s", color=HAND_COLOUR, ms=5)
        if fingers:
            _draw_fingers(ax, fingers[0], dims, color="0.7", lw=1)
            _draw_fingers(ax, fingers[-1], dims, color="0.2", lw=2)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{title} (object frame)")
        ax.set_xlabel("x (m)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    handles: list[Any] = [
        Line2D([], [], color=colours.get(n, _GREY)[0], lw=1.5, label=f"contact {n}") for n in tracks
    ]
    handles += [
        Line2D([], [], ls="none", marker="o", mfc="none", mec="k", ms=7, label="start"),
        Line2D([], [], ls="none", marker="o", color="k", ms=5, label="end"),
    ]
    if len(hand):
        handles += [
            Line2D([], [], ls=":", color=HAND_COLOUR, label="hand frame path"),
            Line2D([], [], ls="none", marker="s", color=HAND_COLOUR, label="hand frame, end"),
        ]
    if fingers:
        handles += [
            Line2D([], [], color="0.7", marker="o", ms=3, lw=1, label="fingers, start"),
            Line2D([], [], color="0.2", marker="o", ms=3, lw=2, label="fingers, end"),
        ]
    top.legend(handles=handles, loc="best", fontsize=7, framealpha=0.8)


def _draw_fingers(
    ax: Any, fingers: dict[str, Any] | None, dims: tuple[int, int], **kw: Any
) -> None:
    if not fingers:
        return
    for f in fingers["fingers"]:
        if f["points"]:
            pts = np.array(f["points"])
            ax.plot(pts[:, dims[0]], pts[:, dims[1]], "-o", ms=3, **kw)


def _plot_surface(
    surf: Any, tracks: dict[str, np.ndarray], colours: Looks, *, mesh: bool = False
) -> None:
    """The contacts' tracks in the surface's coordinates ``(u, v)``; a mesh has none, so its
    tracks are unrolled about the object's z axis: the azimuth of the contact's position and
    its height (a revolved mesh's ``u`` and ``v``)."""
    every_u: list[float] = []
    every_v: list[float] = []
    for name, tr in tracks.items():
        c = colours.get(name, _GREY)[0]
        if mesh:
            u, v = np.degrees(np.arctan2(tr[:, 1], tr[:, 0])), tr[:, 2]
        else:
            u, v = np.degrees(tr[:, 3]), tr[:, 4]
        surf.plot(u, v, "-", color=c, label=f"contact {name}", gid=f"data:{name}")
        surf.plot(u[0], v[0], "o", mfc="none", mec=c, ms=7)
        surf.plot(u[-1], v[-1], "o", color=c, ms=5)
        every_u += [float(x) for x in u]
        every_v += [float(x) for x in v]
    _at_least(surf, "y", every_v, _MIN_SPAN_V)
    _at_least(surf, "x", every_u, _MIN_SPAN_U)
    if mesh:
        surf.set_xlabel("azimuth about the object's z axis (deg)")
        surf.set_ylabel("z (m)")
        surf.set_title("contact trajectories unrolled about z (open: start, dot: end)")
    else:
        surf.set_xlabel("u, angle about the axis (deg)")
        surf.set_ylabel("v, along the axis (m)")
        surf.set_title("contact trajectories over the surface (open: start, dot: end)")
    surf.grid(alpha=0.3)
    surf.legend(loc="best", fontsize=7)


def _error_axes(err: Any, values: list[float]) -> None:
    err.set_ylabel("task error Σ|T − Π_C(T)|² (N², torques over ρ)")
    if values and min(values) > 0 and max(values) / min(values) > 100:
        err.set_yscale("log")
    else:  # an error of 1e-31 is 0: drawn so
        _at_least(err, "y", values, max(_flat_span(values), _MIN_SPAN_ERROR))
    err.grid(alpha=0.3)


def _index_axes(err: Any) -> Any:
    idx = err.twinx()
    idx.set_ylabel("weighted index Π W σᵢ (m³)")
    return idx


def _finger_series(
    fingers: Iterable[tuple[dict[str, Any], float]],
) -> dict[str, list[tuple[float, float]]]:
    """Each finger's (x, index) from ``(state, x)`` pairs."""
    series: dict[str, list[tuple[float, float]]] = {}
    for state, x in fingers:
        for f in state["fingers"]:
            series.setdefault(f["name"], []).append((x, f["index"]))
    return series


def _plot_conditioning(err: Any, log: RunLog, colours: Looks) -> None:
    """A run that only conditions: the task error and each finger's index per iteration."""
    errors = [m.data["value"] for m in log.topic("/bb/task_error")]
    values = [e["error"] for e in errors]
    handles: list[Any] = []
    if errors:
        (line,) = err.plot(
            [e["iteration"] for e in errors],
            values,
            "-",
            color=ERROR_COLOUR,
            label="task error",
            gid="data:task_error",
        )
        handles.append(line)
    _error_axes(err, values)
    for p in log.values("phase"):
        if p["phase"] == "comply":
            line = err.axvline(p["iteration"], color="0.5", ls="--", lw=1, label="object converged")
            handles.append(line)
    fingers = [
        (m.data["value"], m.data["value"]["iteration"])
        for m in log.topic("/bb/fingers")
        if m.data.get("writer") in _CONDITIONING
    ]
    if fingers:
        _plot_series(_index_axes(err), _finger_series(fingers), None, colours, "index", handles)
    err.set_xlabel("conditioning iteration (count)")
    title = "task error and finger conditioning"
    executed = [p for p in phases(log) if p.name == "execution"]
    if executed:  # no iterations there: said, not drawn
        title += f"\n(then executed on the proxies: {executed[0].t1 - executed[0].t0:.2f} s)"
    err.set_title(title)
    if handles:
        err.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.8)


def _times(log: RunLog, topic: str) -> list[tuple[float, dict[str, Any]]]:
    t_first = log.messages[0].log_time_ns
    return [((m.log_time_ns - t_first) / 1e9, m.data) for m in log.topic(topic)]


def _sensed_turn(log: RunLog) -> list[tuple[float, float]]:
    """The object's turn about its own axis as a simulated hand sensed it (deg), as the run's
    summary counts it (:class:`~mansoc.io.sensed.SensedObject`): every hand state of the held
    object."""
    sensed = SensedObject(friction=0.0)
    out: list[tuple[float, float]] = []
    for t, d in _times(log, "/hw/hand/state"):
        before = sensed.samples
        sensed.update(d)
        if sensed.samples > before:
            out.append((t, math.degrees(sensed.turn)))
    return out


def _split(points: list[tuple[float, float]], timeline: list[Phase] | None) -> list[np.ndarray]:
    """``points`` (t, y) cut into one run of points per phase (no timeline: one run)."""
    if timeline is None:
        return [np.array(points)] if points else []
    runs: list[np.ndarray] = []
    for p in timeline:
        last = p is timeline[-1]
        inside = [(t, y) for t, y in points if p.t0 <= t < p.t1 or (last and t == p.t1)]
        if inside:
            runs.append(np.array(inside))
    return runs


def _shade(ax: Any, timeline: list[Phase], *, labels: bool) -> list[Any]:
    handles: dict[str, Any] = {}
    for p in timeline:
        patch = ax.axvspan(p.t0, p.t1, color=PHASE_COLOURS.get(p.name, "0.9"), zorder=0, lw=0)
        patch.set_gid(f"phase:{p.name}")
        if labels and p.name == "regrasp":
            ax.text(
                0.5 * (p.t0 + p.t1),
                0.98,
                p.label.removeprefix("replacing "),
                transform=ax.get_xaxis_transform(),
                rotation=90,
                va="top",
                ha="center",
                fontsize=6,
                color="0.35",
            )
        handles.setdefault(
            p.name,
            Patch(
                color=PHASE_COLOURS.get(p.name, "0.9"),
                label="finger replacement" if p.name == "regrasp" else p.name,
            ),
        )
    return list(handles.values())


def _plot_timeline(err: Any, log: RunLog, colours: Looks, timeline: list[Phase]) -> None:
    """A run that goes on: the task error and each finger's index over time, by phase."""
    handles = _shade(err, timeline, labels=True)
    errors = [(t, float(d["value"]["error"])) for t, d in _times(log, "/bb/task_error")]
    for i, seg in enumerate(_split(errors, timeline)):
        (line,) = err.plot(
            seg[:, 0],
            seg[:, 1],
            "-",
            marker=".",
            ms=3,
            color=ERROR_COLOUR,
            label="task error",
            gid="data:task_error",
        )
        if i == 0:
            handles.insert(0, line)
    _error_axes(err, [y for _, y in errors])
    fingers = [(d["value"], t) for t, d in _times(log, "/bb/fingers")]
    if fingers:
        _plot_series(_index_axes(err), _finger_series(fingers), timeline, colours, "index", handles)
    err.set_xlabel("time since the run started (s)")
    err.set_title("task error and finger conditioning, by phase")
    err.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.8)


def _plot_series(
    ax: Any,
    series: dict[str, list[tuple[float, float]]],
    timeline: list[Phase] | None,
    colours: Looks,
    quantity: str,
    handles: list[Any],
) -> None:
    """Each named series, one line per phase it spans (its legend entry once; no timeline:
    one line), on ``ax``, whose limits keep round-off flat."""
    every: list[float] = []
    for n, pts in series.items():
        every += [y for _, y in pts]
        for i, seg in enumerate(_split(pts, timeline)):
            (line,) = ax.plot(
                seg[:, 0],
                seg[:, 1],
                lw=1,
                **_look(colours, n),
                label=f"{quantity} of {n}",
                gid=f"data:{quantity}:{n}",
            )
            if i == 0:
                handles.append(line)
    _at_least(ax, "y", every, _flat_span(every))


def _plot_actuation(ax: Any, log: RunLog, colours: Looks, timeline: list[Phase]) -> None:
    """Actuation over time: the object's angle and each contact's grip force, by phase."""
    handles = _shade(ax, timeline, labels=False)
    angles = [(t, float(d["value"]["angle_deg"])) for t, d in _times(log, "/bb/actuation")]
    for i, seg in enumerate(_split(angles, timeline)):
        (line,) = ax.plot(
            seg[:, 0], seg[:, 1], "-", color="black", label="object angle", gid="data:angle"
        )
        if i == 0:
            handles.insert(0, line)
    sensed = _sensed_turn(log)
    if sensed:
        (line,) = ax.plot(
            [t for t, _ in sensed],
            [a for _, a in sensed],
            "--",
            color="dimgray",
            lw=1.0,
            label="object angle as sensed",
            gid="data:sensed_angle",
        )
        handles.insert(1, line)
    _at_least(ax, "y", [y for _, y in angles] + [a for _, a in sensed], 10.0)
    ax.set_xlabel("time since the run started (s)")
    ax.set_ylabel("object angle about z (deg)")
    ax.grid(alpha=0.3)
    eqs = [(t, d["value"]) for t, d in _times(log, "/bb/equilibrium")]
    if eqs:
        forces = ax.twinx()
        series: dict[str, list[tuple[float, float]]] = {}
        for t, e in eqs:
            if e["feasible"]:
                for c in e["contacts"]:
                    series.setdefault(c["name"], []).append((t, float(c["normal_force"])))
        _plot_series(forces, series, timeline, colours, "grip", handles)
        forces.set_ylabel("grip: normal force (N)")
    ax.set_title("actuation: object angle and grip forces, by phase")
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.8, ncols=2)
