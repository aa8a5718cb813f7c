"""Mesh objects (docs/meshes.md), each against its analytic counterpart, interleaved in the
same run so that the host's noise falls on both alike:

- the Object Prerogative's migration on the 256-segment mesh cylinder against the analytic
  cylinder's, from the same start (fig5: one contact fixed at 0°, the other from 60° and 2 cm
  up, unit robustness);
- the whole Conditioning agent on fig10 (four fingers, the hand moving) on the mesh cylinder,
  its signed-distance grid cached, against the analytic fig10;
- three free contacts on a 20,000-face bottle (configs/objects/make_objects.py's bottle, 384
  segments round) against three on the analytic cylinder of the bottle's radius, from the
  points of configs/mesh_bottle.yaml;
- the signed-distance grid of the mug: its build against its cached load;
- building a mesh surface (corner normals, neighbours, creases) for the shipped objects."""

from __future__ import annotations

import math
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import Figure, ms, timed

__all__ = ["big_bottle", "distance_grid_cache", "mesh_hand", "mesh_migration"]

R = 0.0508
STARTS = [(0.0, 0.0), (math.radians(60.0), 0.02)]


def mesh_migration(root: Path) -> list[Figure]:
    from mansoc.config.meshes import load_mesh
    from mansoc.domain.conditioning import migrate
    from mansoc.domain.grasp import ContactSystem, GraspObject
    from mansoc.domain.mesh import MeshSurface, mesh_contacts, mesh_object
    from mansoc.domain.objects import Cylinder
    from mansoc.domain.task import Task

    surface = load_mesh(root / "configs" / "objects" / "cylinder.stl").surface
    task = Task.uniform(1.0)
    mesh_obj = mesh_object(surface, 0.5)
    sites = [[R * math.cos(u), R * math.sin(u), v] for u, v in STARTS]
    points = surface.closest(np.array(sites))
    exact = GraspObject.with_friction(Cylinder(R), 0.5)
    outcome: dict[str, tuple[float, int]] = {}

    def condition(name: str, cs: ContactSystem) -> None:
        steps = 0
        step = migrate(cs, task, [False, True], max_step=0.004)
        while step.improved and steps < 500:
            steps += 1
            step = migrate(step.contacts, task, [False, True], max_step=0.004)
        outcome[name] = (step.error, steps)

    mesh_t, exact_t = [], []
    for _ in range(9):  # interleaved: the host's noise falls on both alike
        mesh_t += timed(lambda: condition("mesh", mesh_contacts(mesh_obj, points)), 1)
        exact_t += timed(
            lambda: condition(
                "exact", exact.contacts([u for u, _ in STARTS], [v for _, v in STARTS])
            ),
            1,
        )
    ratio = statistics.median(mesh_t) / statistics.median(exact_t)
    built = {}
    for name in ("cylinder.stl", "bottle.ply", "mug.ply"):
        path = root / "configs" / "objects" / name
        loaded = load_mesh(path)
        v, f = loaded.surface.vertices, loaded.surface.faces
        built[name] = (len(f), timed(lambda v=v, f=f: MeshSurface.from_arrays(v, f), 3))
    (e_mesh, i_mesh), (e_exact, i_exact) = outcome["mesh"], outcome["exact"]
    return [
        Figure(
            "meshes",
            f"fig5 migration on the mesh cylinder ({i_mesh} steps, error {e_mesh:.6f})",
            ms(mesh_t),
            f"analytic cylinder {ms(exact_t)} ({i_exact} steps, error {e_exact:.6f})",
            f"{ratio:.1f}x its time",
            "conditioning ≤ 3x the analytic (issue 18; here the Object Prerogative alone)",
            ratio <= 3.0,
        ),
        *(
            Figure("meshes", f"building the surface of {name} ({faces} faces)", ms(times))
            for name, (faces, times) in built.items()
        ),
    ]


def _ratio_figure(measure: str, mesh_t: list[float], exact_t: list[float], baseline: str) -> Figure:
    ratio = statistics.median(mesh_t) / statistics.median(exact_t)
    return Figure(
        "meshes",
        measure,
        ms(mesh_t),
        f"{baseline} {ms(exact_t)}",
        f"{ratio:.1f}x its time",
        "at most 3x the analytic cylinder's (issue 18)",
        ratio <= 3.0,
    )


def _side_by_side(
    mesh_exp: Any, exact_exp: Any, rounds: int
) -> tuple[list[float], list[float], dict[str, tuple[float, int]]]:
    """The Conditioning agent on each experiment, alternately, ``rounds`` times: the times and
    each one's (error, iterations)."""
    from mansoc import experiment

    outcome: dict[str, tuple[float, int]] = {}

    def condition(name: str, exp: Any) -> None:
        out, cs = experiment.condition(exp)
        outcome[name] = (cs.evaluate(exp.task).error, out.iterations)

    mesh_t, exact_t = [], []
    for _ in range(rounds):
        mesh_t += timed(lambda: condition("mesh", mesh_exp), 1)
        exact_t += timed(lambda: condition("exact", exact_exp), 1)
    return mesh_t, exact_t, outcome


def mesh_hand(root: Path) -> list[Figure]:
    """fig10 on the mesh cylinder against the analytic fig10: the whole Conditioning agent."""
    from mansoc import experiment

    configs = root / "configs"
    mesh_exp = experiment.load(configs / "mesh_cylinder_hand.yaml", progress=False)
    exact_exp = experiment.load(configs / "fig10_four_fingers.yaml", progress=False)
    mesh_t, exact_t, outcome = _side_by_side(mesh_exp, exact_exp, 7)
    (e_mesh, i_mesh), (e_exact, i_exact) = outcome["mesh"], outcome["exact"]
    return [
        _ratio_figure(
            f"fig10 on the mesh cylinder, whole agent ({i_mesh} iterations, error {e_mesh:.5f})",
            mesh_t,
            exact_t,
            f"analytic fig10 ({i_exact}, {e_exact:.5f})",
        )
    ]


def big_bottle(root: Path, tmp: Path) -> list[Figure]:
    """Three contacts on a 20,000-face bottle against three on the analytic cylinder."""
    import importlib.util

    import yaml

    from mansoc import experiment

    spec = importlib.util.spec_from_file_location(
        "make_objects", root / "configs" / "objects" / "make_objects.py"
    )
    assert spec is not None
    assert spec.loader is not None
    make = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make)
    mesh = make.bottle(sections=384)
    path = tmp / "bottle-20k.ply"
    mesh.export(path)
    cfg = yaml.safe_load((root / "configs" / "mesh_bottle.yaml").read_text())
    cfg["object"]["file"] = str(path)
    mesh_cfg = tmp / "bottle-20k.yaml"
    mesh_cfg.write_text(yaml.safe_dump(cfg))
    mesh_exp = experiment.load(mesh_cfg, progress=False)
    # The analytic cylinder of the bottle's body, its frame where the bottle's is (the centre of
    # mass), from the same points.
    cfg["object"] = {"shape": "cylinder", "radius": 0.035, "friction": 0.5}
    exact_cfg = tmp / "cylinder-35.yaml"
    exact_cfg.write_text(yaml.safe_dump(cfg))
    exact_exp = experiment.load(exact_cfg, progress=False)
    mesh_t, exact_t, outcome = _side_by_side(mesh_exp, exact_exp, 3)
    (e_mesh, i_mesh), (e_exact, i_exact) = outcome["mesh"], outcome["exact"]
    faces = len(mesh.faces)
    return [
        _ratio_figure(
            f"three contacts on a {faces}-face bottle ({i_mesh} iterations, error {e_mesh:.4f})",
            mesh_t,
            exact_t,
            f"analytic cylinder ({i_exact}, {e_exact:.4f})",
        )
    ]


def distance_grid_cache(root: Path, tmp: Path) -> list[Figure]:
    """The mug's signed-distance grid (the links' clearance): built, and loaded from the cache."""
    from mansoc.config.meshes import load_mesh
    from mansoc.domain.distance_grid_cache import (
        CLEARANCE_MARGIN,
        CLEARANCE_SPACING,
        load_or_build_grid,
    )

    surface = load_mesh(root / "configs" / "objects" / "mug.ply").surface
    built, loaded = [], []
    for k in range(3):
        cache = tmp / f"grid-{k}"

        def build(cache: Path = cache) -> None:
            assert not load_or_build_grid(
                surface, CLEARANCE_SPACING, CLEARANCE_MARGIN, cache_dir=cache
            )[1]

        def load(cache: Path = cache) -> None:
            assert load_or_build_grid(
                surface, CLEARANCE_SPACING, CLEARANCE_MARGIN, cache_dir=cache
            )[1]

        built += timed(build, 1)
        loaded += timed(load, 3)
    ratio = statistics.median(built) / statistics.median(loaded)
    return [
        Figure(
            "meshes",
            f"the mug's signed-distance grid ({len(surface.faces)} faces, 3 mm), cached load",
            ms(loaded),
            f"its build {ms(built)}",
            f"{ratio:.0f}x faster",
        )
    ]
