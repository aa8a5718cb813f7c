"""An experiment file becomes its domain models.

:func:`load` validates the YAML, resolves the hand model, checks every contact's finger against
it and builds the models: the object with its contact model, the task, the starting contact
system, and the hand with a workspace model per finger (cached on disk); with an arm, the arm's
bound on the hand frame, and a starting frame the arm cannot reach is refused (ConfigError, exit
code 2). :func:`placement` is where the object and the hand sit in the arm's world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mansoc.config import ExperimentConfig, hand_model_path, load_experiment, load_hand_model
from mansoc.config.meshes import load_mesh
from mansoc.config.schema import MeshConfig
from mansoc.domain.arm import ArmBound, Puma560
from mansoc.domain.catalogue import hand_placement, placed_contacts
from mansoc.domain.distance_grid_cache import clearance_grid
from mansoc.domain.geometry import Transform
from mansoc.domain.grasp import ContactSystem, GraspObject
from mansoc.domain.hand import FingerReach, Hand
from mansoc.domain.mesh import mesh_contacts, mesh_object
from mansoc.domain.task import Task
from mansoc.domain.workspace import WorkspaceModel
from mansoc.domain.workspace_cache import load_or_build
from mansoc.errors import ConfigError
from mansoc.experiment.recorded import RecordedStart, recorded_start
from mansoc.io.execution import Placement
from mansoc.society.agents.context import ConditioningModels, reach_all

__all__ = ["Experiment", "gravity", "load", "placement"]


@dataclass(frozen=True, eq=False)
class Experiment:
    """Everything an experiment file describes: the validated config and its domain models."""

    path: Path
    config: ExperimentConfig
    models: ConditioningModels
    warnings: tuple[str, ...] = ()  # what loading found but did not refuse (an open mesh)

    # The models under the names the rest of the code reads them by.
    @property
    def obj(self) -> GraspObject:
        return self.models.obj

    @property
    def task(self) -> Task:
        return self.models.task

    @property
    def contacts(self) -> ContactSystem:
        """The starting contact system."""
        return self.models.start

    @property
    def contact_names(self) -> tuple[str, ...]:
        return self.models.names

    @property
    def contact_fingers(self) -> tuple[str | None, ...]:
        return self.models.fingers

    @property
    def hand(self) -> Hand | None:
        return self.models.hand

    @property
    def hand_frame(self) -> Transform | None:
        return self.models.hand_frame

    def finger_reaches(self, contacts: ContactSystem | None = None) -> list[FingerReach]:
        """The Finger Prerogative for every contact that has a finger, at the hand frame."""
        if self.hand_frame is None:
            return []
        reaches = reach_all(self.models, self.hand_frame, contacts or self.contacts)
        return [reaches[i] for i in sorted(reaches)]


def load(path: Path | str, *, progress: bool = True) -> Experiment:
    """Load an experiment file and build its models. ConfigError on any bad input."""
    p = Path(path)
    cfg = load_experiment(p)
    notes: tuple[str, ...] = ()
    if isinstance(cfg.object, MeshConfig):
        obj, start, notes = _mesh(cfg, cfg.object, p)
    else:
        obj = GraspObject.with_friction(
            cfg.object.surface(), cfg.object.friction, cfg.object.torque_scale
        )
        start = _analytic_start(cfg, obj)
    task = Task(np.array(cfg.task.robustness), np.array(cfg.task.load), cfg.task.error)
    recorded = None if cfg.start is None else recorded_start(cfg, p, Path(cfg.start.catalogue))
    hand, frame, arm = (
        _hand(cfg, p, progress, recorded) if cfg.hand is not None else (None, None, None)
    )
    if recorded is not None:
        assert hand is not None
        assert frame is not None
        start = placed_contacts(start, [ct.finger for ct in cfg.contacts], hand, frame)
        notes = (
            *notes,
            f"started from {recorded.catalogue}: approach"
            f" ({', '.join(f'{x:+.3f}' for x in recorded.direction)}) at"
            f" {math.degrees(recorded.roll):.0f}°, task distance {recorded.task_distance:g}",
        )
    cond = cfg.conditioning
    models = ConditioningModels(
        obj=obj,
        task=task,
        start=start,
        names=tuple(ct.name for ct in cfg.contacts),
        fingers=tuple(ct.finger for ct in cfg.contacts),
        fixed=tuple(ct.fixed for ct in cfg.contacts),
        hand=hand,
        hand_frame=frame,
        clearance=cfg.hand.clearance if cfg.hand is not None else 0.0,
        max_iterations=cond.max_iterations,
        tolerance=cond.tolerance,
        object_step=cond.object_step,
        hand_step=cond.hand_step,
        hand_rotation_step=math.radians(cond.hand_rotation_step_deg),
        min_hand_step=cond.min_hand_step,
        hand_pattern_moves=cond.hand_pattern_moves,
        arm=arm,
        object_descent=cond.object_descent,
    )
    return Experiment(path=p, config=cfg, models=models, warnings=notes)


def _analytic_start(cfg: ExperimentConfig, obj: GraspObject) -> ContactSystem:
    """The starting contacts on an analytic shape: their surface coordinates, or the closest
    surface point to each contact's ``point``."""
    u, v = np.zeros(len(cfg.contacts)), np.zeros(len(cfg.contacts))
    at = [i for i, c in enumerate(cfg.contacts) if c.start.point is not None]
    if at:
        u[at], v[at] = obj.surface.closest(np.array([cfg.contacts[i].start.point for i in at]))
    for i, c in enumerate(cfg.contacts):
        if c.start.point is None:
            u[i], v[i] = c.start.uv
    return obj.contacts(u, v)


def _mesh(
    cfg: ExperimentConfig, mesh: MeshConfig, path: Path
) -> tuple[GraspObject, ContactSystem, tuple[str, ...]]:
    """A mesh object, read from its file, and the starting contacts at the surface points
    closest to theirs; with a hand, the links' clearance from the mesh's signed-distance grid
    (cached). A mesh is held, not turned: finger gaits on a mesh are refused, not built yet
    (docs/meshes.md)."""
    if cfg.actuation is not None and cfg.actuation.motion != "hold":
        raise ConfigError(
            "a mesh object is held, not turned by finger gaits, for now (docs/meshes.md)",
            path=str(path),
            field="actuation.motion",
        )
    file = Path(mesh.file)
    if not file.is_absolute():
        file = path.parent / file
    center = mesh.center if isinstance(mesh.center, str) else list(mesh.center)
    loaded = load_mesh(
        file,
        scale=mesh.scale,
        center=center,
        torque_scale=mesh.torque_scale,
        fillet=mesh.fillet,
        field="object.file",
    )
    distance = None
    if cfg.hand is not None:
        distance = clearance_grid(loaded.surface).sample
    obj = mesh_object(loaded.surface, mesh.friction, distance)
    points = [c.start.point for c in cfg.contacts]
    assert all(pt is not None for pt in points)  # the schema's check
    start = mesh_contacts(obj, loaded.surface.closest(np.array(points, dtype=float)))
    return obj, start, loaded.warnings


def _hand(
    cfg: ExperimentConfig, path: Path, progress: bool, recorded: RecordedStart | None = None
) -> tuple[Hand, Transform, ArmBound | None]:
    """The hand with its fingers' workspace models, its starting frame (``recorded``'s
    placement, when the experiment starts from a catalogue) and the arm's bound."""
    assert cfg.hand is not None
    model = load_hand_model(hand_model_path(cfg.hand.model, path))
    for i, c in enumerate(cfg.contacts):
        if c.finger is not None and c.finger not in model.finger_names:
            raise ConfigError(
                f"hand {model.name!r} has no finger {c.finger!r}"
                f" (it has {', '.join(model.finger_names)})",
                path=str(path),
                field=f"contacts[{i}].finger",
            )
    workspaces: dict[str, WorkspaceModel] = {}
    by_key: dict[str, WorkspaceModel] = {}
    for spec in model.fingers:
        ws, _ = load_or_build(
            spec.model, cfg.hand.workspace_bin, progress=progress, label=spec.name
        )
        workspaces[spec.name] = by_key.setdefault(ws.key, ws)
    hand = Hand(model, workspaces)
    frame = cfg.hand.frame.transform()
    if recorded is not None:
        frame = hand_placement(hand, recorded.direction, recorded.roll)
    arm = _arm_bound(cfg, frame)
    if arm is not None and not arm.reaches(frame):
        margin = arm.margin_of(frame)
        raise ConfigError(
            "the arm cannot reach the starting hand frame"
            + (
                " at all"
                if margin == -math.inf
                else f" with a {cfg.world.joint_margin_deg:g}° joint margin"
                f" (best {math.degrees(margin):.2f}°)"
            ),
            path=str(path),
            field="hand.frame",
        )
    return hand, frame, arm


def _arm_bound(cfg: ExperimentConfig, start: Transform) -> ArmBound | None:
    """The arm as it bounds the hand, from the experiment's ``world`` (None: no arm)."""
    world = cfg.world
    if world.arm == "none":
        return None
    tool = world.tool.transform()
    margin = math.radians(world.joint_margin_deg)
    if world.object is not None:
        return ArmBound(Puma560(), world.object.transform(), tool, margin)
    return ArmBound.at_ready(Puma560(), start, tool, margin)


def gravity(exp: Experiment) -> tuple[float, float, float]:
    """Gravity in the object's frame at the start (m/s²): the actuation's, or straight down
    along −z. A simulated hand's world is that frame."""
    g = (0.0, 0.0, -9.81) if exp.config.actuation is None else exp.config.actuation.gravity
    return (float(g[0]), float(g[1]), float(g[2]))


def placement(exp: Experiment) -> Placement:
    """Where the object and the hand's tool sit in the arm's world."""
    arm = exp.models.arm
    if arm is not None:
        return Placement(arm.object_in_world, arm.hand_on_flange)
    world = exp.config.world
    tool = world.tool.transform()
    if world.object is not None:
        return Placement(world.object.transform(), tool)
    assert exp.hand_frame is not None
    return Placement.default(exp.hand_frame, tool)
