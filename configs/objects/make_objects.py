"""The shipped mesh objects (configs/objects/), made from trimesh's primitives, revolutions and
booleans (manifold3d): run ``.venv/bin/python configs/objects/make_objects.py`` to write them
again. Each is closed (watertight), in metres, its own frame at its base's centre (the reader
moves the object frame to the centre of mass, docs/meshes.md).

- ``cylinder.stl``: the paper's 4 in (0.1016 m) cylinder, 0.3 m long, 256 segments round.
- ``box.stl``: 80 × 60 × 50 mm (sharp edges: the crease angle keeps its faces flat).
- ``bottle.ply``: a revolved bottle, 0.22 m tall: a 35 mm body, a shoulder, a 12 mm neck.
- ``mug.ply``: a revolved cup with a 5 mm wall and a bottom, and a handle (a torus's half),
  joined into one solid.
- ``tool.ply``: a non-convex part like a hammer: a 20 mm handle and a head across it.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent

__all__ = ["OBJECTS", "bottle", "box", "cylinder", "mug", "tool", "write"]


def cylinder(sections: int = 256) -> trimesh.Trimesh:
    mesh = trimesh.creation.cylinder(radius=0.0508, height=0.3, sections=sections)
    mesh.apply_translation([0.0, 0.0, 0.15])
    return mesh


def box() -> trimesh.Trimesh:
    mesh = trimesh.creation.box((0.08, 0.06, 0.05))
    mesh.apply_translation([0.0, 0.0, 0.025])
    return mesh


def bottle(sections: int = 96, rings: int = 24) -> trimesh.Trimesh:
    """A body, a rounded shoulder and a neck, revolved about z (profile: radius, height)."""
    body = [(0.035, 0.0), (0.035, 0.14)]
    shoulder = [
        (0.012 + 0.023 * math.cos(a), 0.14 + 0.04 * math.sin(a))
        for a in np.linspace(0.0, math.pi / 2, rings)[1:]
    ]
    neck = [(0.012, 0.22)]
    profile = np.array([(0.0, 0.0), *body, *shoulder, *neck, (0.0, 0.22)])
    return trimesh.creation.revolve(profile, sections=sections)


def mug(sections: int = 96) -> trimesh.Trimesh:
    """A cup (outer radius 40 mm, 95 mm tall, a 5 mm wall and bottom) and a handle."""
    wall = np.array(
        [(0.0, 0.0), (0.04, 0.0), (0.04, 0.095), (0.035, 0.095), (0.035, 0.005), (0.0, 0.005)]
    )
    cup = trimesh.creation.revolve(wall, sections=sections)
    ring = trimesh.creation.torus(0.03, 0.006, major_sections=48, minor_sections=16)
    ring.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
    ring.apply_translation([0.04, 0.0, 0.05])
    keep = trimesh.creation.box((0.05, 0.02, 0.08))  # the ring's outer half only
    keep.apply_translation([0.04 + 0.025, 0.0, 0.05])
    handle = trimesh.boolean.intersection([ring, keep], engine="manifold")
    return trimesh.boolean.union([cup, handle], engine="manifold")


def tool() -> trimesh.Trimesh:
    """A handle (a 20 mm cylinder, 0.2 m long, along x) and a head across its end."""
    handle = trimesh.creation.cylinder(radius=0.01, height=0.2, sections=48)
    handle.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0]))
    head = trimesh.creation.box((0.03, 0.09, 0.03))
    head.apply_translation([0.1, 0.0, 0.0])
    part = trimesh.boolean.union([handle, head], engine="manifold")
    part.apply_translation([0.0, 0.0, 0.015])
    return part


OBJECTS = {
    "cylinder.stl": cylinder,
    "box.stl": box,
    "bottle.ply": bottle,
    "mug.ply": mug,
    "tool.ply": tool,
}


def write(directory: Path = HERE) -> list[Path]:
    """Write every object into ``directory``; the paths written."""
    out = []
    for name, make in OBJECTS.items():
        mesh = make()
        if not mesh.is_watertight:
            raise RuntimeError(f"{name} is not closed")
        path = directory / name
        mesh.export(path)
        out.append(path)
    return out


if __name__ == "__main__":
    for path in write(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE):
        print(path)
