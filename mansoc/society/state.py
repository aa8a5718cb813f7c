"""The entries of the dynamic state model: what lives on the blackboard.

Each key holds a frozen pydantic model, so a value read cannot be changed behind its writer's
back, every write serialises to JSON for the recorder and the bus, and each key's JSON Schema
(``model_json_schema()``) becomes its MCAP channel's schema. Vectors are lists of floats in SI
units in the object frame unless a field says otherwise.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict

from mansoc.society.blackboard import Key

__all__ = [
    "ACTUATION",
    "CONDITIONING",
    "CONTACTS",
    "EQUILIBRIUM",
    "FINGERS",
    "HAND_FRAME",
    "HAND_SCORE",
    "HW_ARM",
    "HW_HAND",
    "KEYS",
    "PHASE",
    "REGRASP",
    "TASK",
    "TASK_ERROR",
    "ActuationState",
    "ConditioningState",
    "ContactForce",
    "ContactState",
    "ContactsState",
    "EquilibriumState",
    "FingerState",
    "FingersState",
    "HandFrameState",
    "HandScoreState",
    "PhaseState",
    "RegraspState",
    "SensedState",
    "TaskErrorState",
    "TaskState",
]


class State(BaseModel):
    # Finite numbers only: every entry is logged as JSON, and a NaN is refused where it is made.
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class TaskState(State):
    """The task: robustness thresholds Ω_R and the anticipated load Ω_T."""

    robustness: list[float]
    load: list[float]
    labels: list[str]


class ContactState(State):
    name: str
    finger: str | None
    fixed: bool
    u: float
    v: float
    position: list[float]
    normal: list[float]
    # On a mesh: the surface point (its face and barycentric coordinates); u, v are then the
    # local coordinates there, 0 (docs/meshes.md).
    face: int | None = None
    bary: list[float] | None = None


class ContactsState(State):
    """The contact sites (written by the Object Prerogative)."""

    iteration: int
    contacts: list[ContactState]


class TaskErrorState(State):
    """The defined task error of the current contact system, its rank and epsilon (computed
    for the states that stand — the start and every stall; null on the way between, where a
    6-D hull would cost as much as the rest of the iteration)."""

    iteration: int
    error: float
    rank: int
    epsilon: float | None
    residuals: list[float]  # |E(T)|² per requirement, in the task's label order
    gradient_norm: float
    step: float
    stalled: bool
    reach_limited: bool


class HandFrameState(State):
    """The hand frame relative to the object, T_O_H."""

    iteration: int
    position: list[float]
    quaternion_xyzw: list[float]
    displacement: str  # the virtual displacement taken ("start", "+x", "-rz", ...)


class HandScoreState(State):
    """The Hand Prerogative's score: the fingers' index sum (prepare) or compliance error."""

    iteration: int
    phase: Literal["prepare", "comply"]
    score: float
    translation_step: float
    rotation_step: float
    stalled: bool


class FingerState(State):
    name: str
    contact: str
    reachable: bool
    joints: list[float] | None
    index: float
    tip: list[float] | None  # fingertip in the object frame
    points: list[list[float]] | None  # base, flexion axes and tip in the object frame


class FingersState(State):
    """Reach and conditioning of each finger in use (written by the Finger Prerogative)."""

    iteration: int
    fingers: list[FingerState]


class PhaseState(State):
    """Which prerogative the Conditioning agent is complying with, and why."""

    iteration: int
    phase: Literal["start", "object", "comply", "done"]
    reason: str


class ConditioningState(State):
    """The Conditioning agent's outcome."""

    iteration: int
    status: Literal["running", "satisfied", "converged", "iteration_limit", "failed"]
    reason: str


class SensedState(State):
    """The latest sensed state of a hardware proxy (written by the hardware link)."""

    device: str
    seq: int
    t: float
    busy: bool
    rejected: int
    executed: int
    data: dict[str, Any]


class ContactForce(State):
    name: str
    force: list[float]  # applied to the object, object frame (N)
    normal: list[float]
    normal_force: float
    cone_margin: float  # μ f_n − |f_t| (≥ 0 inside the friction cone)


class EquilibriumState(State):
    """The Equilibrium Prerogative's grip forces for the current load."""

    step: int
    feasible: bool
    message: str
    external: list[float]  # the scaled external wrench on the object
    max_intensity: float
    contacts: list[ContactForce]
    torques: dict[str, list[float]]  # finger → joint torques (N·m)


class ActuationState(State):
    """The Actuation agent's command for one control step."""

    step: int
    motion: Literal["hold", "rotate"]
    angle_deg: float
    target_deg: float
    joints: dict[str, list[float]]  # finger → commanded joints


class RegraspState(State):
    """One finger replacement: who is lifted, who holds, where it goes."""

    number: int
    phase: Literal["lift", "place", "caught"]  # caught: the held subset failed its trial
    finger: str
    contact: str
    cause: str
    held: list[str]
    held_error: float
    held_max_intensity: float
    held_forces: list[ContactForce] = []  # the held subset's grip while the finger is off
    from_uv: list[float]
    to_uv: list[float] | None
    index_before: float
    index_after: float | None


TASK = Key("task", TaskState)
CONTACTS = Key("contacts", ContactsState)
TASK_ERROR = Key("task_error", TaskErrorState)
HAND_FRAME = Key("hand_frame", HandFrameState)
HAND_SCORE = Key("hand_score", HandScoreState)
FINGERS = Key("fingers", FingersState)
PHASE = Key("phase", PhaseState)
CONDITIONING = Key("conditioning", ConditioningState)
HW_ARM = Key("hw_arm", SensedState)
HW_HAND = Key("hw_hand", SensedState)
ACTUATION = Key("actuation", ActuationState)
EQUILIBRIUM = Key("equilibrium", EquilibriumState)
REGRASP = Key("regrasp", RegraspState)

KEYS: dict[str, type[State]] = {
    k.name: k.type for k in list(globals().values()) if isinstance(k, Key)
}
"""Every blackboard key of a conditioning run and the type it holds (each also as a typed
:class:`~mansoc.society.blackboard.Key` constant: ``view.read(FINGERS)`` is a ``FingersState``)."""
