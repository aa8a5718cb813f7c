"""Hand model files, such as ``configs/hands/utah_mit.yaml``: fingers, mounts and the palm."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import Field, NonNegativeFloat, ValidationError

from mansoc.config.files import read_yaml_mapping, validation_error
from mansoc.config.schema import Name, PoseConfig, Strict, Vector3, Vector4
from mansoc.domain.finger import FingerModel
from mansoc.domain.hand import FingerSpec, HandBody, HandModel
from mansoc.errors import ConfigError

__all__ = ["HandFile", "hand_model_path", "load_hand_model"]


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


class HandBodyFile(Strict):
    """The hand's body for physics (``mansoc proxy hand --sim mujoco``)."""

    link_radius: float = Field(0.003, gt=0, le=0.05, description="link capsule radius (m)")
    link_mass: Vector3 = (0.030, 0.020, 0.015)
    joint_torque_max: Vector4 = (2.0, 2.5, 1.5, 1.0)
    joint_damping: NonNegativeFloat = Field(0.02, le=10.0)

    def body(self) -> HandBody:
        return HandBody(
            self.link_radius,
            self.link_mass,
            self.joint_torque_max,
            self.joint_damping,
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
    body: HandBodyFile = HandBodyFile()

    def model(self) -> HandModel:
        specs = tuple(
            FingerSpec(f.name, (f.kinematics or self.finger).model(), f.mount.transform())
            for f in self.fingers
        )
        return HandModel(self.name, specs, np.array(self.palm_size), self.body.body())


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
            Path(__file__).resolve().parents[2] / "configs" / "hands" / f"{model}.yaml"
        )
    for c in candidates:
        if c.is_file():
            return c
    if model.endswith((".yaml", ".yml")):
        raise ConfigError(
            f"no hand model file {str(candidates[0])!r}",
            path=str(config_path or ""),
            field="hand.model",
        )
    raise ConfigError(
        f"unknown hand model {model!r}", path=str(config_path or ""), field="hand.model"
    )


def load_hand_model(path: Path) -> HandModel:
    """Load a hand model file; ConfigError naming the field on any problem."""
    data = read_yaml_mapping(path)
    try:
        return HandFile.model_validate(data).model()
    except ValidationError as exc:
        raise validation_error(exc, str(path)) from None
    except ValueError as exc:
        raise ConfigError(str(exc), path=str(path)) from None
