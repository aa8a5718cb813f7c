"""Mesh object files (STL, OBJ, PLY, GLB) read through trimesh into a
:class:`~mansoc.domain.mesh.MeshSurface` (docs/meshes.md).

The file's units are scaled by ``scale`` (metres per file unit). The object frame's origin is
the centre of mass: trimesh's mass properties (uniform density) for a closed mesh; for one that
is not closed, which has no inside and so no volume, the area-weighted centroid of its surface —
the documented fallback, with a warning naming the consequence (the centre of mass, the signed
distance and the physics are then guesses). ``center`` given as three numbers (file units, as
the file's vertices) overrides both. A bad file is one :class:`~mansoc.errors.ConfigError`
naming the file: missing, not a mesh, empty, non-finite vertices, degenerate (no area, or
faces of zero area), or larger than :data:`MAX_FACES` faces.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from mansoc.domain.mesh import MeshSurface
from mansoc.errors import ConfigError, ModelError

__all__ = ["MAX_FACES", "LoadedMesh", "load_mesh"]

MAX_FACES = 200_000  # a grasp planner needs the shape, not a scan's every triangle
SUFFIXES = (".stl", ".obj", ".ply", ".glb")


@dataclass(frozen=True)
class LoadedMesh:
    """A mesh object as read: its surface (object frame) and what the reading found."""

    surface: MeshSurface
    center_in_file: tuple[float, float, float]  # the object frame's origin, file units
    volume: float | None  # m³; None when the mesh is not closed
    warnings: tuple[str, ...]


def load_mesh(
    path: str | Path,
    *,
    scale: float = 1.0,
    center: str | Sequence[float] = "auto",
    torque_scale: float | None = None,
    fillet: float = 0.0,
    field: str = "object.file",
) -> LoadedMesh:
    """Read the mesh at ``path`` (module doc); ``field`` names it in errors."""
    where = str(path)

    def bad(message: str) -> ConfigError:
        return ConfigError(message, path=where, field=field)

    p = Path(path)
    if not p.is_file():
        raise bad("no such file")
    if p.suffix.lower() not in SUFFIXES:
        raise bad(f"not a mesh file (expected one of {', '.join(SUFFIXES)})")
    if not (np.isfinite(scale) and scale > 0):
        raise bad("scale must be a positive finite number")
    try:
        mesh = trimesh.load(p, force="mesh", process=False)
    except Exception as exc:  # trimesh raises what its parsers raise: any of them is "not a mesh"
        raise bad(f"not a readable mesh ({type(exc).__name__}: {exc})".splitlines()[0]) from None
    if not isinstance(mesh, trimesh.Trimesh):
        raise bad("not a triangle mesh")
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if len(faces) == 0 or len(vertices) == 0:
        raise bad("the mesh is empty")
    if not np.isfinite(vertices).all():
        raise bad("the mesh has NaN or infinite vertices")
    mesh.merge_vertices()  # an STL repeats every vertex per face: one surface, not loose facets
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if len(faces) > MAX_FACES:
        raise bad(f"{len(faces)} faces: more than {MAX_FACES} (simplify the mesh first)")
    areas = np.asarray(mesh.area_faces, dtype=float)
    if not float(areas.sum()) > 0:
        raise bad("the mesh is degenerate: it has no area")
    if float(areas.min()) <= 1e-12 * float(areas.sum()):
        raise bad(
            f"the mesh is degenerate: {int((areas <= 1e-12 * areas.sum()).sum())} faces "
            "of zero area"
        )
    warnings: list[str] = []
    closed = bool(mesh.is_watertight)
    if closed and float(mesh.volume) < 0:
        mesh.invert()  # faces wound inward throughout: the outside is the other side
        faces = np.asarray(mesh.faces, dtype=np.int64)
    solid = closed and float(mesh.volume) > 0
    volume = float(mesh.volume) * scale**3 if solid else None
    if isinstance(center, str):
        if center != "auto":
            raise bad("center must be 'auto' or three numbers")
        if solid:
            origin = np.asarray(mesh.center_mass, dtype=float)
        else:
            origin = np.asarray(areas @ mesh.triangles_center / areas.sum(), dtype=float)
    else:
        origin = np.asarray(center, dtype=float)
        if origin.shape != (3,) or not np.isfinite(origin).all():
            raise bad("center must be 'auto' or three finite numbers")
    if not closed:
        warnings.append(
            f"{where}: the mesh is not closed (watertight): its centre of mass is its surface's"
            " centroid, and the inside, the signed distance and the physics are guesses"
        )
    try:
        surface = MeshSurface.from_arrays((vertices - origin) * scale, faces, torque_scale, fillet)
    except ModelError as exc:
        raise bad(str(exc)) from None
    return LoadedMesh(
        surface, (float(origin[0]), float(origin[1]), float(origin[2])), volume, tuple(warnings)
    )
