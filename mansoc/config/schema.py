"""The experiment schema (pydantic): what an experiment YAML may say.

The schema is strict: unknown keys, non-finite numbers, wrong lengths, duplicate names, unknown
fingers or hand models are errors. Angles may be given in degrees where the key ends in
``_deg``; everything is SI internally.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    NonNegativeFloat,
    PositiveFloat,
    PositiveInt,
    ValidationError,
    model_validator,
)

from mansoc.config.files import read_yaml_mapping, validation_error
from mansoc.domain.geometry import Transform
from mansoc.domain.objects import Cylinder, Sphere

__all__ = [
    "ConditioningConfig",
    "ContactConfig",
    "CylinderConfig",
    "ExperimentConfig",
    "HandConfig",
    "MeshConfig",
    "Name",
    "PoseConfig",
    "SphereConfig",
    "Strict",
    "TaskConfig",
    "Vector3",
    "Vector4",
    "load_experiment",
]

# Bounds on every number, far beyond any real experiment: a value past them is a typo, and
# would otherwise validate and then overflow (1e300 squared) deep inside the maths.
Bounded = Annotated[float, Field(ge=-1e6, le=1e6)]
Vector3 = Annotated[tuple[Bounded, Bounded, Bounded], Field(description="three numbers")]
Vector4 = Annotated[tuple[Bounded, Bounded, Bounded, Bounded], Field(description="four numbers")]
Wrench = Annotated[
    tuple[Bounded, Bounded, Bounded, Bounded, Bounded, Bounded],
    Field(description="six numbers: force x, y, z, torque x, y, z (object frame)"),
]
Length = Annotated[float, Field(gt=0, le=10.0, description="metres")]
Name = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_\-]{0,63}$")]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True, strict=False)


# -- object ------------------------------------------------------------------------------------
class CylinderConfig(Strict):
    """A circular cylinder about the object's z axis; no ``length`` means infinite."""

    shape: Literal["cylinder"]
    radius: Length
    length: Annotated[float, Field(gt=0, le=100.0)] | None = None
    friction: NonNegativeFloat = Field(le=10.0, description="static coefficient of friction μ")
    torque_scale: Length | None = Field(None, description="ρ; default: the radius")

    def surface(self) -> Cylinder:
        return Cylinder(self.radius, self.length)

    def v_problem(self, v: float) -> str | None:
        """What is wrong with a contact's starting ``v`` on this shape, or None."""
        if self.length is not None and abs(v) > self.length / 2:
            return "v lies beyond the cylinder's length"
        return None


class SphereConfig(Strict):
    """A sphere centred on the object frame's origin."""

    shape: Literal["sphere"]
    radius: Length
    friction: NonNegativeFloat = Field(le=10.0)
    torque_scale: Length | None = None

    def surface(self) -> Sphere:
        return Sphere(self.radius)

    def v_problem(self, v: float) -> str | None:
        """What is wrong with a contact's starting ``v`` (latitude) on this shape, or None."""
        if abs(v) > math.pi / 2 + 1e-12:
            return "sphere latitude must be within ±90°"
        return None


class MeshConfig(Strict):
    """A triangle mesh read from a file (docs/meshes.md): the object frame at its centre of
    mass; its contacts start at points (``start: {point: [x, y, z]}``)."""

    shape: Literal["mesh"]
    file: str = Field(
        min_length=1, description="STL, OBJ, PLY or GLB; a relative path is from the experiment"
    )
    scale: float = Field(1.0, gt=0.0, le=1e3, description="metres per file unit")
    center: Literal["auto"] | Vector3 = Field(
        "auto", description="the object frame's origin in file units; auto: the centre of mass"
    )
    friction: NonNegativeFloat = Field(le=10.0, description="static coefficient of friction μ")
    torque_scale: Length | None = Field(
        None, description="ρ; default: half the smallest extent of the oriented bounding box"
    )
    fillet: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="m: a crease's normals blend over this width on each side (a rounded edge);"
        " 0: sharp",
    )

    def v_problem(self, v: float) -> str | None:
        return None  # a mesh's contacts start at points


ObjectConfig = Annotated[CylinderConfig | SphereConfig | MeshConfig, Field(discriminator="shape")]


# -- task --------------------------------------------------------------------------------------
class TaskConfig(Strict):
    """Robustness thresholds Ω_R and the anticipated load Ω_T (a wrench to apply)."""

    robustness: Wrench = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    load: Wrench = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    error: Literal["distance", "paper"] = Field(
        "distance",
        description="the task error: the distance of each requirement to the wrench set the"
        " contacts can apply (default), or the paper's basis formula (docs/conventions.md)",
    )

    @model_validator(mode="after")
    def _non_negative(self) -> TaskConfig:
        if any(x < 0 for x in self.robustness):
            raise ValueError("robustness thresholds must be non-negative")
        return self


# -- contacts ----------------------------------------------------------------------------------
class SurfacePointConfig(Strict):
    """Where a contact starts: surface coordinates — ``u`` or ``u_deg``, and ``v`` or ``v_deg``
    (default v = 0) — or, for any shape, a ``point`` (object frame, m) brought to the closest
    surface point."""

    point: Vector3 | None = None
    u: Annotated[float, Field(ge=-100.0, le=100.0)] | None = None
    u_deg: Annotated[float, Field(ge=-3600.0, le=3600.0)] | None = None
    v: Annotated[float, Field(ge=-100.0, le=100.0)] | None = None
    v_deg: Annotated[float, Field(ge=-3600.0, le=3600.0)] | None = None

    @model_validator(mode="after")
    def _one_of_each(self) -> SurfacePointConfig:
        if self.point is not None:
            if any(x is not None for x in (self.u, self.u_deg, self.v, self.v_deg)):
                raise ValueError("give a point or surface coordinates, not both")
            return self
        if (self.u is None) == (self.u_deg is None):
            raise ValueError("give exactly one of u and u_deg (or a point)")
        if self.v is not None and self.v_deg is not None:
            raise ValueError("give at most one of v and v_deg")
        return self

    @property
    def uv(self) -> tuple[float, float]:
        u = self.u if self.u is not None else math.radians(self.u_deg or 0.0)
        if self.v_deg is not None:
            return u, math.radians(self.v_deg)
        return u, self.v or 0.0


class ContactConfig(Strict):
    """A contact site: its starting surface point, the finger that makes it, whether it moves."""

    name: Name
    start: SurfacePointConfig
    finger: Name | None = None
    fixed: bool = False


# -- hand --------------------------------------------------------------------------------------
class PoseConfig(Strict):
    """A pose: position (m) and roll-pitch-yaw about fixed x, y, z (degrees, URDF order)."""

    position: Vector3
    rpy_deg: Vector3 = (0.0, 0.0, 0.0)

    def transform(self) -> Transform:
        return Transform.from_xyz_rpy(self.position, self.rpy_deg, degrees=True)


class HandConfig(Strict):
    """Which hand model, and the hand frame H relative to the object frame O."""

    model: str = "utah_mit"
    frame: PoseConfig
    clearance: NonNegativeFloat = Field(
        0.003, le=0.1, description="the virtual object is inflated by this much (m)"
    )
    workspace_bin: PositiveFloat = Field(
        0.00635, ge=0.001, le=0.1, description="workspace model bin size (m)"
    )


class ConditioningConfig(Strict):
    """Limits of the Conditioning agent's search."""

    max_iterations: PositiveInt = Field(500, le=1_000_000)
    tolerance: NonNegativeFloat = Field(1e-9, le=1e6)
    object_step: PositiveFloat = Field(
        0.004,
        le=0.1,
        description="largest site travel per steepest-descent step (m); a Gauss-Newton step "
        "travels at most 32 times it",
    )
    object_descent: Literal["gauss_newton", "steepest"] = Field(
        "gauss_newton",
        description="the Object Prerogative's descent of the distance error: Gauss-Newton on "
        "the residuals in a growing trust region, or fixed-bound steepest descent (the paper's "
        "error is always descended by steepest descent)",
    )
    hand_step: PositiveFloat = Field(
        0.002, le=0.1, description="virtual displacement of the hand (m)"
    )
    hand_rotation_step_deg: PositiveFloat = Field(
        1.0, le=45.0, description="virtual rotation (degrees)"
    )
    min_hand_step: PositiveFloat = Field(
        0.00025, le=0.1, description="the hand's step is halved down to this before it stalls (m)"
    )
    hand_pattern_moves: bool = Field(
        False,
        description="after the best virtual displacement, also try 2-16x further along it and "
        "along the twelve scores' gradient (default: the paper's plain one-step search)",
    )


class WorldConfig(Strict):
    """Where things are for the arm: the object in the world (arm base) frame, the hand on the
    arm's flange. Without ``object`` the object is placed where the arm, at its ready posture,
    holds the hand at the planned starting frame."""

    object: PoseConfig | None = None
    tool: PoseConfig = PoseConfig(position=(0.0, 0.0, 0.12))
    arm: Literal["puma560", "none"] = Field(
        "puma560",
        description="the arm that carries the hand; it bounds the hand frames the planner may"
        " take (none: the hand moves freely)",
    )
    joint_margin_deg: float = Field(
        2.0,
        ge=0.0,
        le=45.0,
        description="a hand frame is reachable when the arm's IK keeps this far from every"
        " joint limit (degrees)",
    )


class ExecutionConfig(Strict):
    """How the conditioned grasp is executed on the proxies."""

    states: Literal["final", "intermediate"] = Field(
        "final", description="send only the final conditioned state, or intermediate ones too"
    )
    stiffness: PositiveFloat = Field(200.0, le=2000.0, description="finger stiffness (N/m)")
    guarded: bool = True
    timeout_s: PositiveFloat = Field(10.0, le=120.0)
    track_every: int = Field(
        5, ge=1, le=100, description="actuation: send the fingers' sites every this many steps"
    )


class EnvelopeConfig(Strict):
    """The task's conditioning envelope: Actuation is indulged while every bound holds."""

    min_index: NonNegativeFloat = Field(
        1.5e-4, le=1.0, description="least weighted index of any finger"
    )
    min_joint_weight: float = Field(
        0.05, ge=0.0, le=1.0, description="least raised-cosine joint-limit weight W of any finger"
    )
    max_error: NonNegativeFloat = Field(1e-6, le=1e6, description="largest task error of the grasp")
    min_epsilon: NonNegativeFloat = Field(0.0, le=1e3, description="least Ferrari–Canny epsilon")
    partitionable: bool = Field(
        False, description="every contact must stay replaceable (some subset without it holds)"
    )
    max_slip_mm: PositiveFloat = Field(
        2.0,
        le=1000.0,
        description="a sensed object (simulated hand) may move at most this far from where the"
        " hand took it (mm)",
    )
    max_slip_speed_mm_s: PositiveFloat = Field(
        10.0,
        le=1e4,
        description="a sensed object may move at most this fast (mm/s): the onset of a slip",
    )
    max_cone_ratio: PositiveFloat = Field(
        1.0,
        le=100.0,
        description="a sensed contact force's |f_t| / (μ f_n) at most this (above 1 it slips)",
    )
    max_contact_loss_ms: NonNegativeFloat = Field(
        50.0,
        le=1000.0,
        description="a finger of the grasp may sense no contact for at most this long (ms): a"
        " contact that flickers for a physics step is not lost",
    )


class LiftTrialConfig(Strict):
    """Before a finger is lifted off an object the hand senses (a simulated hand), the held
    subset is tried: the finger lets go in place, then backs off just off the object while the
    object is watched; if the object moves, the finger is put back (docs/scenarios.md)."""

    enabled: bool = True
    settle_ms: NonNegativeFloat = Field(
        250.0, le=5000.0, description="the finger let go in place: the grasp settles this long"
    )
    hover_mm: NonNegativeFloat = Field(
        3.0,
        le=20.0,
        description="then the finger backs off this far along the contact normal (where it"
        " cannot, it takes the first leg of its planned path off the object)",
    )
    watch_ms: NonNegativeFloat = Field(
        300.0,
        le=5000.0,
        description="the object is watched while the finger backs off and this long after",
    )
    max_slip_mm: PositiveFloat = Field(
        2.0,
        le=100.0,
        description="the object may move this far from where it settled before the finger is"
        " put back and the held subset refused",
    )


class ActuationConfig(Strict):
    """What the Actuation agent does with the conditioned grasp."""

    motion: Literal["hold", "rotate"] = "hold"
    angle_deg: float = Field(
        0.0, ge=-3600.0, le=3600.0, description="rotate: the object about its z axis by this much"
    )
    step_deg: PositiveFloat = Field(1.0, le=10.0, description="rotation per control step")
    mass: NonNegativeFloat = Field(0.5, le=1e4, description="object mass (kg) for the gravity load")
    gravity: Vector3 = Field(
        (0.0, 0.0, -9.81), description="gravity in the object frame at the start (m/s²)"
    )
    min_grip: NonNegativeFloat = Field(
        1.0, le=1e4, description="least normal force per contact (N)"
    )
    held_grip: NonNegativeFloat | None = Field(
        None,
        le=1e4,
        description="least normal force per contact of a subset holding the object while a"
        " finger is replaced (N; default min_grip)",
    )
    held_tilt_deg: NonNegativeFloat = Field(
        0.0,
        le=30.0,
        description="a subset holding the object while a finger is replaced must also hold the"
        " load turned this far each way about two axes perpendicular to it (the support's"
        " margin: a subset that balances the load in one direction only lets it roll off)",
    )
    cone_margin: float = Field(
        0.1,
        ge=0.0,
        lt=1.0,
        description="every grip force stays this fraction of μ inside its friction cone"
        " (|f_t| ≤ (1 − margin) μ f_n), so a planned grasp does not sit on a cone's edge",
    )
    steps: PositiveInt = Field(50, le=100000, description="hold: control steps to hold for")
    duration_s: PositiveFloat | None = Field(
        None,
        le=3600.0,
        description="hold: for this long (s, from the first control step) instead of `steps` —"
        " in the hand's own time where it reports it (a simulated hand's clock), else the wall's",
    )
    rate_hz: PositiveFloat | None = Field(
        None,
        ge=1.0,
        le=10000.0,
        description="the control loop's rate: each step starts on its tick of a clock at this"
        " rate (a step late by more than a few periods restarts the clock; null: each step as"
        " soon as the one before it is done)",
    )
    realtime_priority: int | None = Field(
        None,
        ge=1,
        le=99,
        description="the paced loop's thread at this SCHED_FIFO priority while it paces (needs"
        " rate_hz; where the machine refuses it, the loop paces at the ordinary priority and"
        " logs why; null: the ordinary priority)",
    )
    max_regrasps: PositiveInt = Field(20, le=1000)
    envelope: EnvelopeConfig = EnvelopeConfig()
    lift_trial: LiftTrialConfig = LiftTrialConfig()

    @model_validator(mode="after")
    def _paced_for_realtime(self) -> ActuationConfig:
        if self.realtime_priority is not None and self.rate_hz is None:
            raise ValueError("realtime_priority needs rate_hz: only a paced loop has one")
        return self

    @property
    def holding_grip(self) -> float:
        """The least normal force of a held subset's contact: ``held_grip``, else ``min_grip``."""
        return self.min_grip if self.held_grip is None else self.held_grip


class RecordedStartConfig(Strict):
    """Start where a catalogue's best recorded approach did (docs/catalogue.md)."""

    catalogue: str = Field(
        min_length=1,
        description="a catalogue's directory, or a directory of catalogues (relative to this"
        " file): the same object's, the nearest task's, its best row",
    )


class BusSettings(Strict):
    """The run's bus: ``secure`` names a keys directory (``mansoc keys init``), for mutual TLS
    and access control by role (docs/bus.md)."""

    secure: str | None = Field(
        None, min_length=1, description="a keys directory (relative to this file): secure mode"
    )


class ExperimentConfig(Strict):
    """One experiment: object, task, contacts, hand, and how to run it."""

    name: Name
    description: str = ""
    object: ObjectConfig
    task: TaskConfig = TaskConfig()
    contacts: Annotated[list[ContactConfig], Field(min_length=1, max_length=64)]
    hand: HandConfig | None = None
    conditioning: ConditioningConfig = ConditioningConfig()
    hardware: Literal["embedded", "external", "none"] = "embedded"
    simulation: Literal["kinematic", "mujoco"] = Field(
        "kinematic",
        description="the embedded hand proxy: kinematic (moves to commanded postures) or mujoco"
        " (physics: the object really held)",
    )
    sim_friction: float | None = Field(
        None,
        ge=0.0,
        le=10.0,
        description="with simulation mujoco: the friction the physics uses, whatever the"
        " object's μ the planner plans with",
    )
    world: WorldConfig = WorldConfig()
    bus: BusSettings = BusSettings()
    execution: ExecutionConfig = ExecutionConfig()
    actuation: ActuationConfig | None = None
    start: RecordedStartConfig | None = Field(
        None,
        description="start from a catalogue: replaces hand.frame and the contacts' starts",
    )

    @model_validator(mode="after")
    def _consistent(self) -> ExperimentConfig:
        names = [c.name for c in self.contacts]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"duplicate contact names: {', '.join(dupes)}")
        fingers = [c.finger for c in self.contacts if c.finger is not None]
        if fingers and self.hand is None:
            raise ValueError("contacts name fingers but no hand is given")
        if self.start is not None and (self.hand is None or len(fingers) < len(self.contacts)):
            raise ValueError(
                "start: {catalogue} places a hand: give a hand and every contact a finger"
            )
        twice = sorted({f for f in fingers if fingers.count(f) > 1})
        if twice:
            raise ValueError(f"a finger makes one contact; used more than once: {', '.join(twice)}")
        mesh = isinstance(self.object, MeshConfig)
        for c in self.contacts:
            if mesh and c.start.point is None:
                raise ValueError(f"contact {c.name}: a contact on a mesh starts at a point")
            if c.start.point is not None:
                continue
            problem = self.object.v_problem(c.start.uv[1])
            if problem is not None:
                raise ValueError(f"contact {c.name}: {problem}")
        if self.actuation is not None and self.hand is None:
            raise ValueError("actuation needs a hand")
        rotate = self.actuation is not None and self.actuation.motion == "rotate"
        if rotate and self.actuation is not None and self.actuation.angle_deg == 0:
            raise ValueError("actuation: rotate needs a non-zero angle_deg")
        return self


def load_experiment(path: Path | str) -> ExperimentConfig:
    """Load and validate an experiment file (the schema only; see ``experiment.load``)."""
    p = Path(path)
    data = read_yaml_mapping(p)
    try:
        return ExperimentConfig.model_validate(data)
    except ValidationError as exc:
        raise validation_error(exc, str(p)) from None
