"""Mesh objects (docs/meshes.md): the Object Prerogative's migration on the 256-segment mesh
cylinder against the analytic cylinder's, from the same start (fig5: one contact fixed at 0°,
the other from 60° and 2 cm up, unit robustness), interleaved in the same run; and the cost of
building a mesh surface (corner normals, neighbours) for the shipped objects."""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import numpy as np

from benchmarks.common import Figure, ms, timed

__all__ = ["mesh_migration"]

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
