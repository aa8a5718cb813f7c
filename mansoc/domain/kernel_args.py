"""The compiled kernels' arguments: the structures they take, and domain objects as them.

A kernel takes plain arrays and numbers, one array type per argument (C order, float64,
writable: :func:`arg`), so that the kernels compiled ahead of time are the ones called. The
structures here hold a model's arrays in that form, made once — a finger's kinematics
(:class:`FingerArrays`), a workspace model's grid with its finger (:class:`ReachArrays`), the
fingers of a hand's slots (:class:`SlotArrays`), an object's surface and contact model
(:class:`SiteModel`) — and each lists its arguments in the kernels' order in one place
(``arguments()``). A surface describes itself (``Surface.kernel_shape``); the kernels' codes for
the shapes and contact models they know are here alone (:func:`site_model`,
:func:`clearance_shape`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from mansoc.domain.grasp import GraspObject
    from mansoc.domain.objects import Surface

__all__ = [
    "FingerArrays",
    "ReachArrays",
    "SiteModel",
    "SlotArrays",
    "arg",
    "clearance_shape",
    "site_model",
]

FloatArray = NDArray[np.float64]


def arg(a: Any, dtype: type[np.generic] = np.float64) -> Any:
    # One array type per argument (C order, ``dtype``, writable), so that the kernels compiled
    # ahead of time are the ones called; a read-only input is copied (they are small).
    if type(a) is np.ndarray and a.dtype == dtype and a.flags.c_contiguous:
        return a if a.flags.writeable else a.copy()  # copy(): a fifth of np.require's cost
    return np.require(a, dtype, ["C", "W"])


@dataclass(frozen=True, eq=False)
class SlotArrays:
    """The mounts and kinematics of ``S`` fingers as the kernels take them: rotations
    ``(S, 3, 3)`` and origins ``(S, 3)``, links ``(S, 3)``, abduction offsets, joint ranges
    and nominal postures ``(S, 4)``, reaches ``(S,)``."""

    mount_rotation: FloatArray
    mount_translation: FloatArray
    links: FloatArray
    abduction_offset: FloatArray
    joint_min: FloatArray
    joint_max: FloatArray
    joint_nominal: FloatArray
    reach: FloatArray

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            object.__setattr__(self, name, arg(getattr(self, name)))


@dataclass(frozen=True, eq=False)
class FingerArrays:
    """One finger kinematic model as the kernels take it: links ``(3,)``, the abduction
    offset, joint ranges and nominal posture ``(4,)``."""

    links: FloatArray
    abduction_offset: float
    joint_min: FloatArray
    joint_max: FloatArray
    joint_nominal: FloatArray

    @classmethod
    def of(cls, finger: Any) -> FingerArrays:  # a FingerModel
        return cls(
            arg(np.array(finger.links)),
            float(finger.abduction_offset),
            arg(np.array(finger.joint_min)),
            arg(np.array(finger.joint_max)),
            arg(np.array(finger.joint_nominal)),
        )

    def arguments(self) -> tuple[Any, ...]:
        return (
            self.links,
            self.abduction_offset,
            self.joint_min,
            self.joint_max,
            self.joint_nominal,
        )


@dataclass(frozen=True, eq=False)
class ReachArrays:
    """A workspace model's grid (origin, bin size, index and joint seeds, largest index) and
    its finger's kinematics, as the reach kernel takes them."""

    origin: FloatArray
    bin_size: float
    grid_index: FloatArray
    grid_joints: FloatArray
    max_index: float
    finger: FingerArrays

    def arguments(self) -> tuple[Any, ...]:
        grid = (self.origin, self.bin_size, self.grid_index, self.grid_joints, self.max_index)
        return (*grid, *self.finger.arguments())


@dataclass(frozen=True, eq=False)
class SiteModel:
    """An object as the site kernels know it: a cylinder about z (``kind`` 0) or a sphere (1)
    of ``radius``, point contacts with friction (``columns`` 5) or without (1), the torque
    scale ρ and the centre the torques are taken about."""

    kind: int
    radius: float
    friction: float
    columns: int
    torque_scale: float
    center: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", arg(self.center))

    def arguments(self, u: FloatArray, v: FloatArray) -> tuple[Any, ...]:
        """The site kernels' leading arguments for sites ``(u, v)``."""
        head = (self.kind, self.radius, arg(u), arg(v))
        return (*head, self.friction, self.columns, self.torque_scale, self.center)


_SHAPES = {"cylinder": 0, "sphere": 1}  # the kernels' codes for the shapes they know
_CONTACTS = {"point_with_friction": 5, "frictionless": 1}  # and their contact models' columns


def clearance_shape(surface: Surface | None) -> tuple[int, float, float]:
    """``surface`` as the reach kernel's link clearance takes it: (shape code, radius, half
    length), the code -1 for none or a shape the kernels do not know."""
    shape = None if surface is None else surface.kernel_shape
    if shape is None or shape.name not in _SHAPES:
        return -1, 0.0, 0.0
    return _SHAPES[shape.name], shape.radius, shape.half_length


@functools.lru_cache(maxsize=32)  # by identity (GraspObject is eq=False); asked many times a step
def site_model(obj: GraspObject) -> SiteModel | None:
    """``obj`` as the site kernels know it, or None (a shape or a contact model they do not
    know): then the site fast paths decline."""
    shape, model = obj.surface.kernel_shape, obj.contact_model
    if shape is None or shape.name not in _SHAPES or model.name not in _CONTACTS:
        return None
    if _CONTACTS[model.name] != model.n_columns:
        return None
    return SiteModel(
        _SHAPES[shape.name],
        shape.radius,
        model.friction,
        model.n_columns,
        obj.torque_scale,
        obj.center,
    )
