"""The proxies' commands and replies, as pydantic models: one source for their shape.

Each device's commands are a union discriminated by ``op``. A proxy parses every command it
receives with :func:`parse_command` — types, lengths, finiteness, ranges, no unknown field — and
then checks what the shape cannot say (a finger the hand has, a site inside its workspace, a
symmetric stiffness, a unit quaternion). The journal records commands and replies under the
JSON Schemas derived from the same models (:func:`command_schema`, :func:`reply_schema`), and
docs/bus.md describes them.

A bad command becomes a :class:`CommandError` whose text is one line
naming the field — the error reply; the proxy carries on.
"""

from __future__ import annotations

import functools
from typing import Annotated, Any, Literal, Union, get_args

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

from mansoc.errors import MansocError

__all__ = [
    "ARM_OPS",
    "HAND_OPS",
    "ArmCommand",
    "ArmPlacement",
    "CommandError",
    "FingerCommand",
    "GraspCommand",
    "HandCommand",
    "MeshShape",
    "MoveCommand",
    "ObjectCommand",
    "OpenCommand",
    "PoseCommand",
    "PreshapeCommand",
    "Reply",
    "StatusCommand",
    "command_schema",
    "parse_command",
    "reply_schema",
]


class CommandError(MansocError):
    """A command that fails validation or cannot be executed; the reply's error text."""


Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Vector4 = Annotated[list[float], Field(min_length=4, max_length=4)]
Timeout = Annotated[float, Field(gt=0, le=30.0, description="seconds the command may take")]
_IDENTITY_STIFFNESS = [[200.0, 0.0, 0.0], [0.0, 200.0, 0.0], [0.0, 0.0, 200.0]]


class _Shape(BaseModel):
    # Strict: a number is a number (not a string, not a bool); JSON's NaN and Infinity refused.
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)


class StatusCommand(_Shape):
    """The proxy's own account of itself (answered at once, never queued)."""

    op: Literal["status"]


class MoveCommand(_Shape):
    """The arm: run a VAL II program (its MOVEs planned before any is executed)."""

    op: Literal["move"]
    val: str = Field(description="VAL II text")


class OpenCommand(_Shape):
    """The hand: every finger named (default all) back to the open posture, in joint space."""

    op: Literal["open"]
    timeout_s: Timeout = 5.0
    fingers: Annotated[list[str], Field(min_length=1)] | None = None


class PreshapeCommand(_Shape):
    """The hand: joint-space moves to ``postures`` (finger name → joints, rad)."""

    op: Literal["preshape"]
    timeout_s: Timeout = 5.0
    postures: Annotated[dict[str, Vector4], Field(min_length=1)]


class PoseCommand(_Shape):
    position: Vector3
    quaternion_xyzw: Vector4


class ArmPlacement(_Shape):
    """Where the object and the hand sit on the arm: the object in the arm's world (``T_W_O``,
    at the start) and the hand frame on the flange (``T_6_H``)."""

    object_in_world: PoseCommand
    hand_on_flange: PoseCommand


MAX_MESH_FACES = 200_000  # as a mesh file may have (mansoc.config.meshes.MAX_FACES)


class MeshShape(_Shape):
    """A mesh object's surface in the object frame (m, centre of mass at the origin): its
    vertices, and its faces counter-clockwise seen from outside."""

    vertices: Annotated[list[Vector3], Field(min_length=3, max_length=3 * MAX_MESH_FACES)]
    faces: Annotated[
        list[Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=3, max_length=3)]],
        Field(min_length=1, max_length=MAX_MESH_FACES),
    ]


class ObjectCommand(_Shape):
    """The hand: the object's geometry and where it sits (``hand_frame`` = T_O_H). An analytic
    shape gives its ``radius`` (and ``length``); ``shape: mesh`` its ``mesh``."""

    op: Literal["object"]
    shape: str
    radius: Annotated[float, Field(gt=0, le=2.0)] | None = None
    length: Annotated[float, Field(gt=0, le=10.0)] | None = None
    mesh: MeshShape | None = None
    hand_frame: PoseCommand
    mass: Annotated[float, Field(gt=0, le=1e4)] | None = Field(
        None, description="kg (a simulated hand's object; a kinematic one ignores it)"
    )
    friction: Annotated[float, Field(ge=0, le=10.0)] | None = Field(
        None, description="μ (a simulated hand's object; a kinematic one ignores it)"
    )
    gravity: Vector3 | None = Field(
        None, description="m/s², object frame at the start (a simulated hand's world)"
    )
    arm: ArmPlacement | None = Field(
        None,
        description="where the object and the hand sit on the arm: a simulated hand's palm "
        "follows the arm's state from then on (a kinematic one ignores it)",
    )


class FingerCommand(_Shape):
    """One finger of a grasp: its site and distal direction (hand frame), its stiffness (N/m),
    the approach direction and the pre-grasp stand-off (m)."""

    name: str
    site: Vector3
    distal: Vector3 = Field(default_factory=lambda: [1.0, 0.0, 0.0])
    stiffness: Annotated[list[Vector3], Field(min_length=3, max_length=3)] = Field(
        default_factory=lambda: [list(row) for row in _IDENTITY_STIFFNESS]
    )
    approach: Vector3 | None = None
    standoff: Annotated[float, Field(ge=0.0, le=0.1)] | None = None
    force: Vector3 | None = Field(
        None,
        description="the grip (N, hand frame): the force the fingertip is to apply to the object"
        " once it touches it",
    )


class GraspCommand(_Shape):
    """The hand: each finger to its site, guarded (stopping on contact) by default."""

    op: Literal["grasp"]
    fingers: Annotated[list[FingerCommand], Field(min_length=1)]
    guarded: bool = True
    timeout_s: Timeout = 5.0


_ARM: tuple[type[_Shape], ...] = (StatusCommand, MoveCommand)
_HAND: tuple[type[_Shape], ...] = (
    StatusCommand,
    OpenCommand,
    PreshapeCommand,
    ObjectCommand,
    GraspCommand,
)
_DEVICES = {"arm": _ARM, "hand": _HAND}


def _union(members: tuple[type[_Shape], ...]) -> Any:
    """The members as one union discriminated by ``op``."""
    return Annotated[Union[members], Field(discriminator="op")]  # noqa: UP007


def _ops(members: tuple[type[_Shape], ...]) -> tuple[str, ...]:
    return tuple(sorted(get_args(m.model_fields["op"].annotation)[0] for m in members))


ArmCommand = _union(_ARM)
HandCommand = _union(_HAND)
ARM_OPS = _ops(_ARM)
HAND_OPS = _ops(_HAND)


class Reply(BaseModel):
    """A proxy's reply: ``ok``, the ``op`` it answers, the ``error`` when not ok, and the
    command's results (fields of their own)."""

    model_config = ConfigDict(extra="allow")

    ok: bool
    op: str | None = None
    error: str | None = None


@functools.cache
def _adapter(device: str) -> TypeAdapter[Any]:
    return TypeAdapter(_union(_DEVICES[device]))


def _where(loc: tuple[int | str, ...]) -> str:
    out = ""
    for item in loc[1:]:  # the first is the union's tag
        out += f"[{item}]" if isinstance(item, int) else (f".{item}" if out else str(item))
    return out


def parse_command(device: str, data: dict[str, Any]) -> Any:
    """``data`` as the device's command model; CommandError, one line naming the field."""
    ops = _ops(_DEVICES[device])
    op = data.get("op")
    if op not in ops:
        raise CommandError(f"unknown op {op!r} (the {device} takes {', '.join(ops)})")
    try:
        return _adapter(device).validate_python(data)
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        where = _where(tuple(first["loc"]))
        what = "unknown field" if first["type"] == "extra_forbidden" else first["msg"]
        more = len(exc.errors()) - 1
        tail = f" (and {more} more)" if more else ""
        raise CommandError(f"{where}: {what}{tail}" if where else f"{what}{tail}") from None


@functools.cache
def command_schema(title: str = "mansoc.hw.Command") -> dict[str, Any]:
    """The JSON Schema of every device's commands."""
    every = tuple(dict.fromkeys(_ARM + _HAND))
    return {"title": title, **TypeAdapter(_union(every)).json_schema()}


@functools.cache
def reply_schema(title: str = "mansoc.hw.Reply") -> dict[str, Any]:
    """The JSON Schema of the proxies' replies."""
    return {**Reply.model_json_schema(), "title": title}
