"""The summary's sensed block: drift, the turn about the object's axis unwrapped past 180°,
height lost along gravity, the drop, and the worst cone ratio."""

from __future__ import annotations

import math

import pytest
from scipy.spatial.transform import Rotation

from mansoc.io.sensed import SensedObject


def _state(z_turn_deg: float, position: tuple[float, float, float], force: list[float]) -> dict:
    q = Rotation.from_euler("z", z_turn_deg, degrees=True).as_quat()
    touch = {"point": [0, 0, 0], "normal": [0.0, -1.0, 0.0], "force": force, "link": 3}
    return {
        "released": True,
        "object_pose": {"position": list(position), "quaternion_xyzw": q.tolist()},
        "touch": {"index": touch, "thumb": None},
    }


def test_a_held_turn_is_followed_past_half_a_turn() -> None:
    s = SensedObject(friction=0.5)
    assert s.summary() is None  # nothing released yet
    s.update({"released": False, "object_pose": None})
    assert s.summary() is None
    for deg in range(0, 271, 10):  # a turn of 270°, in steps a sample apart
        s.update(_state(deg, (0.0, 0.0, -0.0002 * deg / 270), [0.0, -2.0, 0.5]))
    out = s.summary()
    assert out is not None
    assert out["object_rotation_deg"] == pytest.approx(270.0, abs=1e-9)
    assert out["height_loss_mm"] == pytest.approx(0.2, abs=1e-9)
    assert out["object_drift_mm"] == pytest.approx(0.2, abs=1e-9)
    assert out["max_cone_ratio"] == pytest.approx(0.5 / (0.5 * 2.0))
    assert out["dropped"] is False


def test_a_fall_or_no_touch_is_a_drop() -> None:
    s = SensedObject(friction=1.0)
    s.update(_state(0, (0.0, 0.0, 0.0), [0.0, -1.0, 0.0]))
    s.update(_state(0, (0.0, 0.0, -0.06), [0.0, -1.0, 0.0]))
    assert s.summary()["dropped"] is True  # type: ignore[index]
    lost = SensedObject(friction=1.0)
    lost.update({**_state(0, (0, 0, 0), [0, -1.0, 0]), "touch": {"index": None}})
    assert lost.summary()["dropped"] is True  # type: ignore[index]
    assert math.isclose(lost.summary()["height_loss_mm"], 0.0)  # type: ignore[index]


def _carried(state: dict, palm_turn_deg: float, palm_at: tuple[float, float, float]) -> dict:
    """``state`` with the palm's pose, and the object carried along with it."""
    r = Rotation.from_euler("z", palm_turn_deg, degrees=True)
    pose = state["object_pose"]
    held = r * Rotation.from_quat(pose["quaternion_xyzw"])
    at = r.apply(pose["position"]) + palm_at
    return {
        **state,
        "object_pose": {"position": at.tolist(), "quaternion_xyzw": held.as_quat().tolist()},
        "palm_pose": {"position": list(palm_at), "quaternion_xyzw": r.as_quat().tolist()},
    }


def test_what_the_arm_does_to_hand_and_object_is_no_drift() -> None:
    """Carried up 3 cm and turned 40° by the arm, the object has not moved in the hand: the
    account is the one of a hand that stood still; the object's own sinking and turn in the
    hand are still counted."""
    still, carried = SensedObject(friction=0.5), SensedObject(friction=0.5)
    for k in range(11):
        state = _state(3.0 * k, (0.0, 0.0, -0.0001 * k), [0.0, -2.0, 0.5])
        still.update(state)
        carried.update(_carried(state, 4.0 * k, (0.0, 0.0, 0.003 * k)))
    a, b = still.summary(), carried.summary()
    assert a is not None
    assert b is not None
    for key in ("object_drift_mm", "object_rotation_deg", "height_loss_mm"):
        assert b[key] == pytest.approx(a[key], abs=1e-9), key
    assert b["height_loss_mm"] == pytest.approx(1.0, abs=1e-9)
    assert b["object_rotation_deg"] == pytest.approx(30.0, abs=1e-9)
