"""Pictures of a catalogue (docs/catalogue.md): the tessellated sphere and the basin maps,
and the sphere as a Foxglove scene (:func:`write_scene`).

- **The sphere** (:func:`draw_sphere`): the icosphere of the sweep's level, each face coloured
  by the integrated error of its vertices' best rows (a direction's best row: the lowest final
  error over its rolls, then the lowest integrated error), grey where every roll of a vertex is
  blocked; the best approaches marked with their rank. Drawn in the object frame, with the
  object's axes.
- **The basin map** (:func:`draw_basins`): over the released contact's starting ``(u, v)``,
  where it ended (``u`` at the end, a cyclic colour) and the final task error.

Both read the tables alone (:func:`mansoc.io.table.read_table`); nothing is worked out again.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from scipy.spatial.transform import Rotation

from mansoc.domain.catalogue import approach_sphere
from mansoc.errors import ConfigError
from mansoc.io.table import ranked, read_table

__all__ = ["best_rows", "draw_basins", "draw_sphere", "plot_catalogue", "write_scene"]


def best_rows(rows: list[dict[str, Any]]) -> dict[int, dict[str, Any]]:
    """Each direction's best row (by final error, then integrated error, iterations, index)."""
    out: dict[int, dict[str, Any]] = {}
    for r in ranked(rows):
        out.setdefault(int(r["approach_index"]), dict(r))
    return out


_BLOCKED = (0.75, 0.75, 0.75, 1.0)  # a face whose every vertex's rolls are all blocked


def _face_colours(
    rows: list[dict[str, Any]], level: int
) -> tuple[np.ndarray, np.ndarray, list[tuple[float, float, float, float]], Normalize]:
    """The sphere's vertices, faces, each face's colour (the mean integrated error of its
    vertices' best rows) and the colour scale."""
    vertices, faces = approach_sphere(level)
    value = np.full(len(vertices), np.nan)
    for a, r in best_rows(rows).items():
        value[a] = r["integrated_error"]
    face_value = np.array([np.nanmean(value[f]) if np.isfinite(value[f]).any() else np.nan
                           for f in faces])  # fmt: skip
    finite = face_value[np.isfinite(face_value)]
    norm = Normalize(float(finite.min()) if finite.size else 0.0,
                     float(finite.max()) if finite.size else 1.0)  # fmt: skip
    cmap = plt.get_cmap("viridis")
    colours = [tuple(cmap(norm(v))) if math.isfinite(v) else _BLOCKED for v in face_value]
    return vertices, faces, colours, norm  # type: ignore[return-value]


def draw_sphere(rows: list[dict[str, Any]], level: int, *, top: int = 5) -> Figure:
    """The tessellated sphere coloured by integrated error, the ``top`` approaches marked."""
    vertices, faces, colours, norm = _face_colours(rows, level)
    best = best_rows(rows)
    cmap = plt.get_cmap("viridis")
    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    ax.add_collection3d(
        Poly3DCollection(vertices[faces], facecolors=colours, edgecolors="k", linewidths=0.2)
    )
    for rank, r in enumerate(ranked(rows)[:top], start=1):
        d = np.array([r["approach_x"], r["approach_y"], r["approach_z"]])
        tip = 1.35 * d
        ax.plot(*np.stack([d, tip]).T, color="tab:red", lw=2)
        ax.text(*(1.45 * d), f"{rank}: {r['roll_deg']:.0f}°", color="tab:red", fontsize=8)
    for k, name in enumerate("xyz"):
        axis = np.zeros(3)
        axis[k] = 1.6
        ax.plot(*np.stack([np.zeros(3), axis]).T, color="k", lw=0.8)
        ax.text(*(1.05 * axis), f"{name}_O", fontsize=8)
    ax.set_xlim(-1.5, 1.5)
    ax.set_ylim(-1.5, 1.5)
    ax.set_zlim(-1.5, 1.5)
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()
    mappable = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(mappable, ax=ax, shrink=0.6, label="integrated error Σ e·s (m) of the best roll")
    blocked = sum(1 for r in rows if r["status"] == "blocked")
    ax.set_title(
        f"approaches: {len(rows)} rows, {blocked} blocked (grey), best {min(top, len(best))}"
        " marked (rank: roll)"
    )
    return fig


def draw_basins(rows: list[dict[str, Any]]) -> Figure:
    """Where the released contact ends, over where it started: ``u`` at the end and the error."""
    done = [r for r in rows if r["status"] != "failed"]
    u0 = np.array([r["u_start_deg"] for r in done])
    v0 = np.array([r["v_start"] for r in done])
    u1 = np.array([r["u_end_deg"] for r in done])
    e1 = np.array([r["error_final"] for r in done])
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    a = left.scatter(u0, v0, c=u1, cmap="twilight", vmin=0, vmax=360, s=40, marker="s")
    fig.colorbar(a, ax=left, label="u at the end (°)")
    b = right.scatter(u0, v0, c=e1, cmap="viridis", s=40, marker="s")
    fig.colorbar(b, ax=right, label="task error at the end")
    for ax, title in ((left, "where the released contact ends"), (right, "its final error")):
        ax.set_xlabel("u at the start (°)")
        ax.set_ylabel("v at the start")
        ax.set_xlim(-5, 360)
        ax.set_title(title)
    return fig


def write_scene(rows: list[dict[str, Any]], level: int, path: Path, *, top: int = 5) -> Path:
    """The sphere as a Foxglove scene in an MCAP file: ``/catalogue/sphere`` (one
    ``SceneUpdate``: the faces coloured as :func:`draw_sphere` colours them, one triangle list
    with a colour per corner; an arrow for each of the ``top`` best approaches), in frame
    ``object``."""
    import foxglove.messages as fm

    from mansoc.io.recorder import Recorder

    vertices, faces, face_colours, _ = _face_colours(rows, level)
    points, colours = [], []
    for f, (red, green, blue, _alpha) in zip(faces, face_colours, strict=True):
        for k in f:
            x, y, z = (float(c) for c in vertices[k])
            points.append(fm.Point3(x=x, y=y, z=z))
            colours.append(fm.Color(r=float(red), g=float(green), b=float(blue), a=1.0))
    origin = fm.Pose(position=fm.Vector3(x=0.0, y=0.0, z=0.0), orientation=fm.Quaternion(w=1.0))
    sphere = fm.TriangleListPrimitive(pose=origin, points=points, colors=colours)
    arrows = []
    for r in ranked(rows)[:top]:
        d = np.array([r["approach_x"], r["approach_y"], r["approach_z"]])
        # An arrow points along its +x: turned onto d (scipy's rotation between the two).
        turn = Rotation.align_vectors([d], [[1.0, 0.0, 0.0]])[0]
        qx, qy, qz, qw = (float(c) for c in turn.as_quat())
        tip = 1.05 * d
        arrows.append(
            fm.ArrowPrimitive(
                pose=fm.Pose(
                    position=fm.Vector3(x=float(tip[0]), y=float(tip[1]), z=float(tip[2])),
                    orientation=fm.Quaternion(x=qx, y=qy, z=qz, w=qw),
                ),
                shaft_length=0.3,
                shaft_diameter=0.03,
                head_length=0.1,
                head_diameter=0.07,
                color=fm.Color(r=0.84, g=0.15, b=0.16, a=1.0),
            )
        )
    entity = fm.SceneEntity(frame_id="object", id="catalogue", triangles=[sphere], arrows=arrows)
    with Recorder(path) as rec:
        rec.write_message("/catalogue/sphere", fm.SceneUpdate(entities=[entity]))
    return path


def plot_catalogue(directory: Path) -> list[Path]:
    """``sphere.png`` (an approach catalogue) and ``basins.png`` (a basin map) in
    ``directory``, for whichever tables it holds; the files written."""
    written = []
    if (directory / "catalogue.parquet").is_file():
        manifest = json.loads((directory / "catalogue.json").read_text())
        fig = draw_sphere(read_table(directory).to_pylist(), int(manifest["level"]))
        fig.savefig(directory / "sphere.png", dpi=110)
        plt.close(fig)
        written.append(directory / "sphere.png")
        rows = read_table(directory).to_pylist()
        written.append(write_scene(rows, int(manifest["level"]), directory / "sphere.mcap"))
    if (directory / "basins.parquet").is_file():
        fig = draw_basins(read_table(directory, "basins").to_pylist())
        fig.savefig(directory / "basins.png", dpi=110)
        plt.close(fig)
        written.append(directory / "basins.png")
    if not written:
        raise ConfigError(f"{directory}: no catalogue or basin map here")
    return written
