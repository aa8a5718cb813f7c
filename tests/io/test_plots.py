"""Figures a reader can trust: the artists of the figures of hold, rotate, fig4, fig10 and the
mug's hold (a mesh), read back — the status in the title, a unit on every axis, one colour per quantity, a legend for
every marker, no zoom onto round-off, and no line crossing a phase boundary — and docs/figures
current with the code that draws them."""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from collections.abc import Iterator
from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from mansoc import experiment
from mansoc.experiment import RunResult
from mansoc.io.plots import draw_run, phases
from mansoc.io.replay import read_run
from tests.conftest import CONFIGS
from tests.io.processes import mansoc, mansoc_run

pytestmark = pytest.mark.usefixtures("workspace")

ROOT = Path(__file__).resolve().parents[2]
NAMES = ["hold", "rotate", "fig4_single_contact", "fig10_four_fingers", "mesh_mug_hold"]
_UNIT = re.compile(r"\(([^()]+)\)$")


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, RunResult]:
    out = tmp_path_factory.mktemp("plots")
    done = {}
    for name in NAMES:
        exp = experiment.load(CONFIGS / f"{name}.yaml", progress=False)
        options = experiment.RunOptions(hardware="none", figure=False)
        done[name] = experiment.run(exp, out / name, options)
    return done


@pytest.fixture(params=NAMES)
def drawn(
    request: pytest.FixtureRequest, runs: dict[str, RunResult]
) -> Iterator[tuple[str, RunResult, Figure]]:
    r = runs[request.param]
    fig = draw_run(read_run(r.mcap), request.param)
    fig.canvas.draw()
    yield request.param, r, fig
    plt.close(fig)


def _data_lines(ax: Axes) -> list[Line2D]:
    return [ln for ln in ax.get_lines() if str(ln.get_gid() or "").startswith("data:")]


def _with_twins(fig: Figure, ax: Axes) -> list[Axes]:
    """``ax`` and the axes drawn over it (a twin with its own y axis)."""
    return [a for a in fig.axes if a.bbox.bounds == ax.bbox.bounds]


def _phase_spans(ax: Axes) -> list[tuple[str, float, float]]:
    spans = []
    for patch in ax.patches:
        gid = str(patch.get_gid() or "")
        if gid.startswith("phase:"):
            x0 = float(patch.get_x())  # type: ignore[attr-defined]
            spans.append((gid.removeprefix("phase:"), x0, x0 + float(patch.get_width())))  # type: ignore[attr-defined]
    return spans


def test_the_title_is_the_summarys_status(drawn: tuple[str, RunResult, Figure]) -> None:
    name, r, fig = drawn
    assert fig.get_suptitle() == f"{name}: {r.summary['status']}"


def test_every_axis_has_a_unit(drawn: tuple[str, RunResult, Figure]) -> None:
    _, _, fig = drawn
    for ax in fig.axes:
        labels = [ax.get_ylabel()]
        if ax.get_xlabel() or not ax.get_shared_x_axes().get_siblings(ax)[1:]:
            labels.append(ax.get_xlabel())
        for label in labels:
            assert _UNIT.search(label), f"{ax.get_title()!r}: {label!r} has no unit"
        for axis in (ax.xaxis, ax.yaxis):
            assert axis.get_offset_text().get_text() == "", ax.get_title()


def test_each_quantity_has_its_colour_and_a_legend(drawn: tuple[str, RunResult, Figure]) -> None:
    _, _, fig = drawn
    legends = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().texts]
    for label in ("start", "end"):
        assert label in legends
    assert not any(re.search(r"\b(\w+) \1\b", t) for t in legends), legends  # "index index"
    for ax in fig.axes:
        lines = {str(ln.get_gid()): ln for a in _with_twins(fig, ax) for ln in _data_lines(a)}
        error = lines.pop("data:task_error", None)
        if error is not None:  # the task error's colour is no finger's
            assert error.get_color() not in {ln.get_color() for ln in lines.values()}


def test_a_mesh_is_drawn_as_its_outline_and_its_tracks_unrolled(
    runs: dict[str, RunResult],
) -> None:
    """The mug's figure: in each view the hull of the mesh's projection (its extent, handle
    and all: 116 × 80 × 95 mm); the surface panel unrolls the tracks about z — each point the
    azimuth and height of the contact's position."""
    import math

    import numpy as np
    from matplotlib.patches import Polygon

    log = read_run(runs["mesh_mug_hold"].mcap)
    fig = draw_run(log, "mesh_mug_hold")
    try:
        top, side, surf = fig.axes[0], fig.axes[1], fig.axes[2]
        for ax, extent in ((top, (0.116, 0.080)), (side, (0.116, 0.095))):
            (outline,) = [p for p in ax.patches if isinstance(p, Polygon)]
            xy = outline.get_xy()
            np.testing.assert_allclose(np.ptp(xy, axis=0), extent, atol=1e-5)
        assert surf.get_xlabel() == "azimuth about the object's z axis (deg)"
        last = log.values("contacts")[-1]["contacts"]
        for c in last:
            (line,) = [ln for ln in surf.get_lines() if ln.get_gid() == f"data:{c['name']}"]
            x, y, z = c["position"]
            assert float(line.get_xdata()[-1]) == pytest.approx(math.degrees(math.atan2(y, x)))
            assert float(line.get_ydata()[-1]) == pytest.approx(z)
    finally:
        plt.close(fig)


def test_round_off_is_drawn_flat(runs: dict[str, RunResult]) -> None:
    fig = draw_run(read_run(runs["fig4_single_contact"].mcap), "fig4")
    try:
        surface = next(ax for ax in fig.axes if ax.get_ylabel().startswith("v,"))
        lo, hi = surface.get_ylim()
        assert hi - lo >= 0.01  # v stays 0 ± 1e-18: drawn as the line v = 0
        assert lo < 0 < hi
    finally:
        plt.close(fig)
    fig = draw_run(read_run(runs["rotate"].mcap), "rotate")
    try:
        error = next(ax for ax in fig.axes if ax.get_ylabel().startswith("task error"))
        lo, hi = error.get_ylim()
        assert hi - lo >= 1e-3  # rotate's error is 0 to 1e-31: flat, not a 1e-13 zoom
    finally:
        plt.close(fig)


def test_no_line_crosses_a_phase_boundary(drawn: tuple[str, RunResult, Figure]) -> None:
    name, _, fig = drawn
    timed = [ax for ax in fig.axes if _phase_spans(ax)]
    if name in ("hold", "rotate", "mesh_mug_hold"):
        assert len(timed) == 2  # the conditioning and the actuation panels share the time axis
        kinds = {k for ax in timed for k, _, _ in _phase_spans(ax)}
        assert {"conditioning", "actuation"} <= kinds
        if name == "rotate":
            assert "regrasp" in kinds
    else:
        assert timed == []  # conditioning only: the iteration axis, one phase
    for ax in timed:
        spans = _phase_spans(ax)
        for a in _with_twins(fig, ax):
            for line in _data_lines(a):
                xs = [float(x) for x in line.get_xdata()]  # type: ignore[union-attr]
                inside = [s for s in spans if s[1] <= min(xs) and max(xs) <= s[2]]
                assert inside, f"{line.get_gid()} from {min(xs)} to {max(xs)} crosses a phase"


def test_phases_follow_the_attention(runs: dict[str, RunResult]) -> None:
    timeline = phases(read_run(runs["rotate"].mcap))
    names = [p.name for p in timeline]
    assert names[:3] == ["start-up", "conditioning", "actuation"]
    assert names.count("regrasp") == sum(
        1 for sw in runs["rotate"].summary["attention_switches"] if sw["cause"].startswith("env")
    )
    assert all(a.t1 == b.t0 for a, b in itertools.pairwise(timeline))
    replaced = [p.label for p in timeline if p.name == "regrasp"]
    assert replaced[0] == "replacing ring"


def test_a_run_that_stops_short_is_titled_so(cache_dir: Path, tmp_path: Path) -> None:
    cfg = (CONFIGS / "fig4_single_contact.yaml").read_text()
    cfg = re.sub(r"(?m)^conditioning:.*$", "", cfg) + "\nconditioning: {max_iterations: 3}\n"
    path = tmp_path / "short.yaml"
    path.write_text(cfg)
    out = tmp_path / "run"
    p = mansoc_run(path, out, cache=cache_dir)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    png = tmp_path / "short.png"
    p = mansoc("plot", str(out / "run.mcap"), "-o", str(png), cache=cache_dir)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert png.stat().st_size > 10_000
    fig = draw_run(read_run(out / "run.mcap"), "short")
    try:
        assert fig.get_suptitle() == "short: iteration_limit"
    finally:
        plt.close(fig)


def test_docs_figures_are_current() -> None:
    manifest = json.loads((ROOT / "docs/figures/manifest.json").read_text())
    code = hashlib.sha256((ROOT / "mansoc/io/plots.py").read_bytes()).hexdigest()
    assert manifest["drawn_by"] == code, "the drawing code changed: run `make figures`"
    pictures = {p.stem for p in (ROOT / "docs/figures").glob("*.png")}
    assert pictures == set(manifest["figures"])
    for name, entry in manifest["figures"].items():
        data = (ROOT / "docs/figures" / f"{name}.png").read_bytes()
        assert hashlib.sha256(data).hexdigest() == entry["png_sha256"], name
    for md in ("figures.md", "scenarios.md"):
        for ref in re.findall(r"\]\(figures/([\w-]+)\.png\)", (ROOT / "docs" / md).read_text()):
            assert ref in manifest["figures"], ref


def test_docs_figures_show_todays_outcomes(runs: dict[str, RunResult]) -> None:
    manifest = json.loads((ROOT / "docs/figures/manifest.json").read_text())["figures"]
    for name, r in runs.items():
        if name in manifest:
            assert manifest[name]["status"] == r.summary["status"], name
            assert manifest[name]["iterations"] == r.summary["iterations"], name
