"""The experiment schema (pydantic) and the loading of experiment and hand-model YAML files.

- :mod:`~mansoc.config.schema` — the experiment schema, ``load_experiment``;
- :mod:`~mansoc.config.hands` — hand model files, ``hand_model_path``, ``load_hand_model``;
- :mod:`~mansoc.config.files` — reading a YAML file that must be a config; errors as one line.
"""

from __future__ import annotations

from mansoc.config.files import MAX_CONFIG_BYTES, read_yaml_mapping
from mansoc.config.hands import HandFile, hand_model_path, load_hand_model
from mansoc.config.schema import (
    ConditioningConfig,
    ContactConfig,
    CylinderConfig,
    ExperimentConfig,
    HandConfig,
    PoseConfig,
    SphereConfig,
    TaskConfig,
    load_experiment,
)

__all__ = [
    "MAX_CONFIG_BYTES",
    "ConditioningConfig",
    "ContactConfig",
    "CylinderConfig",
    "ExperimentConfig",
    "HandConfig",
    "HandFile",
    "PoseConfig",
    "SphereConfig",
    "TaskConfig",
    "hand_model_path",
    "load_experiment",
    "load_hand_model",
    "read_yaml_mapping",
]
