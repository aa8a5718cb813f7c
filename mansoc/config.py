"""The experiment schema (pydantic) and the loading of experiment and hand-model YAML files.

The schema is strict: unknown keys, non-finite numbers, wrong lengths, duplicate names, unknown
fingers or hand models are errors. Files are refused before any work starts when they are not
UTF-8 text, too large to be a config, empty, not a YAML mapping, or repeat a key. Every failure
is a :class:`~mansoc.errors.ConfigError` whose text is one line naming the file and the field.

Angles may be given in degrees where the key ends in ``_deg``; everything is SI internally.
"""

from __future__ import annotations

import math
from collections.abc import Hashable
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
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

from mansoc.domain.finger import FingerModel
from mansoc.domain.geometry import Transform
from mansoc.domain.hand import FingerSpec, HandModel
from mansoc.domain.objects import Cylinder, Sphere
from mansoc.errors import ConfigError

__all__ = [
    "MAX_CONFIG_BYTES",
    "ConditioningConfig",
    "ContactConfig",
    "ExperimentConfig",
    "HandConfig",
    "HandFile",
    "PoseConfig",
    "TaskConfig",
    "hand_model_path",
    "load_experiment",
    "load_hand_model",
    "read_yaml_mapping",
]

MAX_CONFIG_BYTES = 1 << 20
"""Files larger than this (1 MiB) are not configs."""

Vector3 = Annotated[tuple[float, float, float], Field(description="three numbers")]
Vector4 = Annotated[tuple[float, float, float, float], Field(description="four numbers")]
Wrench = Annotated[
    tuple[float, float, float, float, float, float],
    Field(description="six numbers: force x, y, z, torque x, y, z (object frame)"),
]
Name = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_\-]{0,63}$")]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True, strict=False)


# -- object ------------------------------------------------------------------------------------
class CylinderConfig(Strict):
    """A circular cylinder about the object's z axis; no ``length`` means infinite."""

    shape: Literal["cylinder"]
    radius: PositiveFloat
    length: PositiveFloat | None = None
    friction: NonNegativeFloat = Field(description="static coefficient of friction μ")
    torque_scale: PositiveFloat | None = Field(None, description="ρ; default: the radius")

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
    radius: PositiveFloat
    friction: NonNegativeFloat
    torque_scale: PositiveFloat | None = None

    def surface(self) -> Sphere:
        return Sphere(self.radius)

    def v_problem(self, v: float) -> str | None:
        """What is wrong with a contact's starting ``v`` (latitude) on this shape, or None."""
        if abs(v) > math.pi / 2 + 1e-12:
            return "sphere latitude must be within ±90°"
        return None


ObjectConfig = Annotated[CylinderConfig | SphereConfig, Field(discriminator="shape")]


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
    """Surface coordinates: give ``u`` or ``u_deg``, and ``v`` or ``v_deg`` (default v = 0)."""

    u: float | None = None
    u_deg: float | None = None
    v: float | None = None
    v_deg: float | None = None

    @model_validator(mode="after")
    def _one_of_each(self) -> SurfacePointConfig:
        if (self.u is None) == (self.u_deg is None):
            raise ValueError("give exactly one of u and u_deg")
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
        0.003, description="the virtual object is inflated by this much (m)"
    )
    workspace_bin: PositiveFloat = Field(0.00635, description="workspace model bin size (m)")


class ConditioningConfig(Strict):
    """Limits of the Conditioning agent's search."""

    max_iterations: PositiveInt = 500
    tolerance: NonNegativeFloat = 1e-9
    object_step: PositiveFloat = Field(0.004, description="largest site travel per step (m)")
    hand_step: PositiveFloat = Field(0.002, description="virtual displacement of the hand (m)")
    hand_rotation_step_deg: PositiveFloat = Field(1.0, description="virtual rotation (degrees)")
    min_hand_step: PositiveFloat = Field(
        0.00025, description="the hand's step is halved down to this before it stalls (m)"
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


class EnvelopeConfig(Strict):
    """The task's conditioning envelope: Actuation is indulged while every bound holds."""

    min_index: NonNegativeFloat = Field(1.5e-4, description="least weighted index of any finger")
    min_joint_weight: float = Field(
        0.05, ge=0.0, le=1.0, description="least raised-cosine joint-limit weight W of any finger"
    )
    max_error: NonNegativeFloat = Field(1e-6, description="largest task error of the grasp")
    min_epsilon: NonNegativeFloat = Field(0.0, description="least Ferrari–Canny epsilon")
    partitionable: bool = Field(
        False, description="every contact must stay replaceable (some subset without it holds)"
    )


class ActuationConfig(Strict):
    """What the Actuation agent does with the conditioned grasp."""

    motion: Literal["hold", "rotate"] = "hold"
    angle_deg: float = Field(0.0, description="rotate: the object about its z axis by this much")
    step_deg: PositiveFloat = Field(1.0, le=10.0, description="rotation per control step")
    mass: NonNegativeFloat = Field(0.5, description="object mass (kg) for the gravity load")
    gravity: Vector3 = Field(
        (0.0, 0.0, -9.81), description="gravity in the object frame at the start (m/s²)"
    )
    min_grip: NonNegativeFloat = Field(1.0, description="least normal force per contact (N)")
    steps: PositiveInt = Field(50, le=100000, description="hold: control steps to hold for")
    max_regrasps: PositiveInt = Field(20, le=1000)
    envelope: EnvelopeConfig = EnvelopeConfig()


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
    world: WorldConfig = WorldConfig()
    execution: ExecutionConfig = ExecutionConfig()
    actuation: ActuationConfig | None = None

    @model_validator(mode="after")
    def _consistent(self) -> ExperimentConfig:
        names = [c.name for c in self.contacts]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"duplicate contact names: {', '.join(dupes)}")
        fingers = [c.finger for c in self.contacts if c.finger is not None]
        if fingers and self.hand is None:
            raise ValueError("contacts name fingers but no hand is given")
        twice = sorted({f for f in fingers if fingers.count(f) > 1})
        if twice:
            raise ValueError(f"a finger makes one contact; used more than once: {', '.join(twice)}")
        for c in self.contacts:
            problem = self.object.v_problem(c.start.uv[1])
            if problem is not None:
                raise ValueError(f"contact {c.name}: {problem}")
        if self.actuation is not None and self.hand is None:
            raise ValueError("actuation needs a hand")
        rotate = self.actuation is not None and self.actuation.motion == "rotate"
        if rotate and self.actuation is not None and self.actuation.angle_deg == 0:
            raise ValueError("actuation: rotate needs a non-zero angle_deg")
        return self


# -- hand model files ----------------------------------------------------------------------------
class FingerKinematicsFile(Strict):
    links: Vector3
    abduction_offset: NonNegativeFloat = 0.0
    joint_min_deg: Vector4
    joint_max_deg: Vector4
    joint_nominal_deg: Vector4

    def model(self) -> FingerModel:
        return FingerModel(
            links=np.array(self.links),
            abduction_offset=self.abduction_offset,
            joint_min=np.radians(self.joint_min_deg),
            joint_max=np.radians(self.joint_max_deg),
            joint_nominal=np.radians(self.joint_nominal_deg),
        )


class FingerMountFile(Strict):
    name: Name
    mount: PoseConfig
    kinematics: FingerKinematicsFile | None = None


class HandFile(Strict):
    """A hand model file such as ``configs/hands/utah_mit.yaml``."""

    name: Name
    description: str = ""
    palm_size: Vector3
    finger: FingerKinematicsFile
    fingers: Annotated[list[FingerMountFile], Field(min_length=1, max_length=16)]

    def model(self) -> HandModel:
        specs = tuple(
            FingerSpec(f.name, (f.kinematics or self.finger).model(), f.mount.transform())
            for f in self.fingers
        )
        return HandModel(self.name, specs, np.array(self.palm_size))


# -- loading -----------------------------------------------------------------------------------
class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe loader that refuses repeated mapping keys instead of keeping the last."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode) -> dict[Hashable, Any]:
    loader.flatten_mapping(node)
    out: dict[Hashable, Any] = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in out:
            mark = key_node.start_mark
            raise yaml.constructor.ConstructorError(
                None, None, f"repeated key {key!r} (line {mark.line + 1})", mark
            )
        out[key] = loader.construct_object(value_node, deep=True)
    return out


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def read_yaml_mapping(path: Path) -> dict[str, Any]:
    """Read a YAML file that must be a non-empty mapping; ConfigError otherwise."""
    name = str(path)
    try:
        size = path.stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise ConfigError(f"file is {size} bytes, too large to be a config", path=name)
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError("no such file", path=name) from None
    except IsADirectoryError:
        raise ConfigError("is a directory, not a file", path=name) from None
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror or exc}", path=name) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError("not UTF-8 text (binary file?)", path=name) from None
    if "\x00" in text:
        raise ConfigError("not a text file (contains NUL bytes)", path=name)
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = (exc.problem or exc.context or "invalid YAML").strip()
        raise ConfigError(f"YAML syntax error at {where}{problem}", path=name) from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"YAML error: {str(exc).splitlines()[0]}", path=name) from None
    if data is None:
        raise ConfigError("empty file", path=name)
    if not isinstance(data, dict):
        raise ConfigError(f"top level must be a mapping, not {type(data).__name__}", path=name)
    if not all(isinstance(k, str) for k in data):
        raise ConfigError("top-level keys must be strings", path=name)
    return data


def _field_path(loc: tuple[int | str, ...]) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        elif item in ("cylinder", "sphere") and parts:
            continue  # discriminated-union tag, not a user-visible field
        else:
            name = str(item)
            if not name.isprintable() or not name or any(c in name for c in " .[]"):
                name = repr(name)  # an odd key still names itself on one line
            parts.append(("." if parts else "") + name)
    return "".join(parts) or "(top level)"


def _validation_error(exc: ValidationError, path: str) -> ConfigError:
    errors = exc.errors(include_url=False)
    first = errors[0]
    field = _field_path(tuple(first["loc"]))
    msg = str(first["msg"]).replace("Value error, ", "")
    if first["type"] == "extra_forbidden":
        msg = "unknown key"
    elif first["type"] == "missing":
        msg = "required key is missing"
    elif first["type"] == "finite_number":
        msg = "must be a finite number"
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return ConfigError(" ".join(msg.split()) + more, path=path, field=field)


def load_experiment(path: Path | str) -> ExperimentConfig:
    """Load and validate an experiment file (the schema only; see ``experiment.load``)."""
    p = Path(path)
    data = read_yaml_mapping(p)
    try:
        return ExperimentConfig.model_validate(data)
    except ValidationError as exc:
        raise _validation_error(exc, str(p)) from None


def hand_model_path(model: str, config_path: Path | None = None) -> Path:
    """Resolve a hand model name (or a path to a hand file) to a file.

    Looked up in order: a path as given (relative to the config file), ``<config dir>/hands/``,
    and the project's ``configs/hands/``.
    """
    candidates: list[Path] = []
    base = config_path.parent if config_path is not None else Path.cwd()
    if model.endswith((".yaml", ".yml")):
        candidates.append(base / model)
    else:
        candidates.append(base / "hands" / f"{model}.yaml")
        candidates.append(
            Path(__file__).resolve().parent.parent / "configs" / "hands" / f"{model}.yaml"
        )
    for c in candidates:
        if c.is_file():
            return c
    raise ConfigError(
        f"unknown hand model {model!r}", path=str(config_path or ""), field="hand.model"
    )


def load_hand_model(path: Path) -> HandModel:
    """Load a hand model file; ConfigError naming the field on any problem."""
    data = read_yaml_mapping(path)
    try:
        return HandFile.model_validate(data).model()
    except ValidationError as exc:
        raise _validation_error(exc, str(path)) from None
    except ValueError as exc:
        raise ConfigError(str(exc), path=str(path)) from None
