"""Property-based fuzzing of every proxy command schema (unit level: the validators alone).

Whatever arrives, a proxy's validator returns a normalised command or raises CommandError with a
message — never another exception (the proxy would have to answer "internal error"), never a
command with a non-finite number in it. The bus-level counterpart (a thousand bad commands to
each real proxy process) is in test_bus_integration.py.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mansoc.config import hand_model_path, load_hand_model
from mansoc.io.bus import BusConfig
from mansoc.io.proxies.arm import ArmProxy
from mansoc.io.proxies.base import CommandError
from mansoc.io.proxies.finger import FingerTarget
from mansoc.io.proxies.hand import HandProxy
from tests.strategies import json_values

json_value = json_values()
bad = json_value | st.floats(allow_nan=True, allow_infinity=True)


def mostly(good: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """Usually a well-formed value, sometimes anything at all."""
    return st.sampled_from([True, True, True, False]).flatmap(lambda ok: good if ok else bad)


MODEL = load_hand_model(hand_model_path("utah_mit"))


def _site(name: str, theta: list[float], noise: list[float]) -> list[float]:
    spec = MODEL.finger(name)
    return [float(x) for x in spec.mount.apply(spec.model.fk(np.array(theta))) + noise]


# Fingertip sites near (and sometimes beyond) what the finger reaches, in the hand frame.
reachable_site = st.builds(
    _site,
    st.sampled_from(["index", "middle", "ring", "thumb"]),
    st.lists(st.floats(-0.5, 1.8), min_size=4, max_size=4),
    st.lists(st.floats(-0.02, 0.02), min_size=3, max_size=3),
)
metres = st.floats(-0.3, 0.3)
vec3 = mostly(st.lists(metres, min_size=3, max_size=3))
site3 = mostly(reachable_site)
unit3 = mostly(st.lists(st.floats(-1, 1), min_size=3, max_size=3))
names = st.sampled_from(["index", "middle", "ring", "thumb"])
stiffness = mostly(
    st.tuples(st.floats(-100, 2500), st.floats(-100, 2500), st.floats(-100, 2500)).map(
        lambda d: [[d[0], 0, 0], [0, d[1], 0], [0, 0, d[2]]]
    )
)
finger_cmd = st.fixed_dictionaries(
    {"name": mostly(names), "site": site3},
    optional={
        "distal": unit3,
        "approach": unit3,
        "stiffness": stiffness,
    },
)
timeout = mostly(st.floats(0.01, 40))
hand_cmd = st.one_of(
    st.fixed_dictionaries(
        {"op": st.just("grasp"), "fingers": mostly(st.lists(finger_cmd, min_size=1, max_size=4))},
        optional={"guarded": mostly(st.booleans()), "timeout_s": timeout},
    ),
    st.fixed_dictionaries(
        {"op": st.just("open")},
        optional={"fingers": mostly(st.lists(names, max_size=4)), "timeout_s": timeout},
    ),
    st.fixed_dictionaries(
        {
            "op": st.just("object"),
            "shape": mostly(st.sampled_from(["cylinder", "sphere"])),
            "radius": mostly(st.floats(0.001, 3)),
            "hand_frame": mostly(
                st.fixed_dictionaries(
                    {
                        "position": vec3,
                        "quaternion_xyzw": mostly(
                            st.lists(st.floats(-1, 1), min_size=4, max_size=4)
                            .filter(lambda q: float(np.linalg.norm(q)) > 0.1)
                            .map(lambda q: [float(x) for x in np.array(q) / np.linalg.norm(q)])
                        ),
                    }
                )
            ),
        },
        optional={"length": mostly(st.floats(0.001, 12))},
    ),
    st.fixed_dictionaries({"op": st.just("status")}),
    st.dictionaries(st.text(max_size=8), json_value, max_size=4).map(
        lambda d: {"op": "grasp", **d}
    ),
)
mm = st.floats(-1200, 1200).map(lambda v: f"{v:.1f}")
deg = st.floats(-400, 400).map(lambda v: f"{v:.1f}")
near = st.tuples(st.floats(200, 700), st.floats(-400, 400), st.floats(0, 1000), deg, deg, deg).map(
    lambda t: "SET a = TRANS({:.1f}, {:.1f}, {:.1f}, {}, {}, {})".format(*t)
)
program = st.tuples(
    st.floats(-5, 120).map(lambda v: f"SPEED {v:g}"),
    mostly(near).map(str),
    st.sampled_from(["MOVE a", "MOVES a", "MOVE b", "DRIVE 1, 10, 50", ""]),
    st.lists(st.text(max_size=10) | st.just("MOVE a"), max_size=2),
).map(lambda t: "\n".join([t[0], t[1], t[2], *t[3]]))
arm_cmd = st.one_of(
    st.fixed_dictionaries({"op": st.just("move"), "val": mostly(program)}),
    st.fixed_dictionaries({"op": st.just("status")}),
    st.dictionaries(st.text(max_size=6), json_value, max_size=3).map(lambda d: {"op": "move", **d}),
)


def _finite(value: Any) -> bool:
    """No NaN or infinity anywhere in a validated command."""
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, np.ndarray):
        return bool(np.all(np.isfinite(value))) if value.dtype.kind == "f" else True
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, list | tuple):
        return all(_finite(v) for v in value)
    if isinstance(value, FingerTarget):
        return all(
            _finite(x)
            for x in (value.site, value.distal, value.stiffness, value.approach, value.via)
            if x is not None
        )
    return True


def _validated(
    validate: Callable[[dict[str, Any]], dict[str, Any]], command: dict[str, Any]
) -> dict[str, Any] | None:
    """The normalised command, or ``None`` when it is refused with a message."""
    try:
        return validate(command)
    except CommandError as exc:
        message = str(exc)
    assert message, "refused without saying why"
    return None


@pytest.fixture(scope="module")
def hand() -> HandProxy:
    return HandProxy(BusConfig())  # never served: the validator alone


@pytest.fixture(scope="module")
def arm() -> ArmProxy:
    return ArmProxy(BusConfig())


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(command=hand_cmd)
def test_hand_validator_refuses_or_normalises(hand: HandProxy, command: dict[str, Any]) -> None:
    out = _validated(hand.validate, command)
    if out is None:
        return
    assert out["op"] in ("grasp", "open", "object", "status")
    assert _finite(out)
    if out["op"] == "grasp":
        for name, target in out["targets"].items():
            assert name in hand.fingers
            assert float(np.linalg.norm(target.site)) < 1.0
            assert np.all(np.linalg.eigvalsh(target.stiffness) >= 0)
    if "timeout_s" in out:
        assert 0 < out["timeout_s"] <= 30.0


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(command=arm_cmd)
def test_arm_validator_refuses_or_normalises(arm: ArmProxy, command: dict[str, Any]) -> None:
    out = _validated(arm.validate, command)
    if out is None:
        return
    assert out["op"] in ("move", "status")
    assert _finite(out)
