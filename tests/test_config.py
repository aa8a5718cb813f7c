from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from mansoc.config import ExperimentConfig, hand_model_path, load_experiment
from mansoc.errors import ConfigError
from tests.conftest import CONFIGS
from tests.strategies import json_values

GOOD = """\
name: t
object: {shape: cylinder, radius: 0.05, friction: 0.5}
contacts:
  - {name: c1, start: {u_deg: 90}}
"""


def write(tmp_path: Path, text: str | bytes, name: str = "exp.yaml") -> Path:
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    return p


def test_defaults_and_degrees(tmp_path: Path) -> None:
    cfg = load_experiment(write(tmp_path, GOOD))
    assert cfg.task.robustness == (1.0,) * 6
    assert cfg.hardware == "embedded"
    assert cfg.contacts[0].start.uv == pytest.approx((math.pi / 2, 0.0))
    assert cfg.conditioning.max_iterations == 500


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_configs_validate(path: Path) -> None:
    cfg = load_experiment(path)
    assert cfg.name == path.stem


BAD = {
    "unknown top key": (GOOD + "colour: blue\n", "colour: unknown key"),
    "unknown nested key": (
        GOOD.replace("friction: 0.5", "friction: 0.5, mass: 2"),
        "object.mass: unknown key",
    ),
    "negative friction": (GOOD.replace("0.5}", "-0.5}"), "object.friction"),
    "nan radius": (GOOD.replace("radius: 0.05", "radius: .nan"), "object.radius"),
    "infinite load": (
        GOOD + "task: {load: [0, .inf, 0, 0, 0, 0]}\n",
        "task.load[1]: must be a finite number",
    ),
    "short robustness": (GOOD + "task: {robustness: [1, 1, 1]}\n", "task.robustness"),
    "negative robustness": (GOOD + "task: {robustness: [1, -1, 1, 1, 1, 1]}\n", "non-negative"),
    "unknown shape": (GOOD.replace("cylinder", "torus"), "object"),
    "both u and u_deg": (
        GOOD.replace("{u_deg: 90}", "{u_deg: 90, u: 1}"),
        "exactly one of u and u_deg",
    ),
    "no contacts": (GOOD.split("contacts:")[0] + "contacts: []\n", "contacts"),
    "duplicate contact names": (
        GOOD + "  - {name: c1, start: {u: 0}}\n",
        "duplicate contact names: c1",
    ),
    "finger without hand": (GOOD.replace("{name: c1,", "{name: c1, finger: index,"), "no hand"),
    "bad hardware": (GOOD + "hardware: simulated\n", "hardware"),
    "missing name": ("\n".join(GOOD.splitlines()[1:]) + "\n", "name: required key is missing"),
    "wrong type": (GOOD.replace("radius: 0.05", "radius: wide"), "object.radius"),
    "sphere latitude": (
        GOOD.replace("cylinder", "sphere").replace("{u_deg: 90}", "{u: 0, v_deg: 95}"),
        "latitude",
    ),
    "beyond finite length": (
        GOOD.replace("friction: 0.5", "friction: 0.5, length: 0.1").replace(
            "{u_deg: 90}", "{u: 0, v: 0.2}"
        ),
        "length",
    ),
    "repeated key": (GOOD + "name: again\n", "repeated key 'name'"),
    "yaml syntax": (GOOD + "task: {robustness: [1, 1\n", "YAML syntax error at line"),
    "not a mapping": ("- just\n- a list\n", "top level must be a mapping"),
    "empty": ("", "empty file"),
    "comment only": ("# nothing\n", "empty file"),
    "binary": (b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe", "not UTF-8"),
    "nul bytes": ("name: t\x00\n", "NUL"),
    "nan start angle": (GOOD.replace("{u_deg: 90}", "{u_deg: .nan}"), "contacts[0].start.u_deg"),
    "string iterations": (
        GOOD + "conditioning: {max_iterations: many}\n",
        "conditioning.max_iterations",
    ),
    "zero iterations": (
        GOOD + "conditioning: {max_iterations: 0}\n",
        "conditioning.max_iterations",
    ),
    "negative tolerance": (GOOD + "conditioning: {tolerance: -1}\n", "conditioning.tolerance"),
    "hand frame short": (GOOD + "hand: {frame: {position: [0, 0]}}\n", "hand.frame.position"),
    "hand unknown key": (
        GOOD + "hand: {frame: {position: [0, 0, 0]}, colour: red}\n",
        "hand.colour",
    ),
    "finger twice": (
        GOOD.replace("{name: c1,", "{name: c1, finger: index,")
        + "  - {name: c2, finger: index, start: {u: 0}}\nhand: {frame: {position: [0, 0, 0]}}\n",
        "used more than once: index",
    ),
    "actuation without hand": (GOOD + "actuation: {motion: hold}\n", "actuation needs a hand"),
    "rotate without angle": (
        GOOD + "hand: {frame: {position: [0, 0, 0]}}\nactuation: {motion: rotate}\n",
        "non-zero angle_deg",
    ),
    "stiffness too high": (GOOD + "execution: {stiffness: 1.0e6}\n", "execution.stiffness"),
    "real-time priority unpaced": (
        GOOD + "hand: {frame: {position: [0, 0, 0]}}\nactuation: {realtime_priority: 10}\n",
        "realtime_priority needs rate_hz",
    ),
    "real-time priority out of range": (
        GOOD
        + "hand: {frame: {position: [0, 0, 0]}}\n"
        + "actuation: {rate_hz: 1000, realtime_priority: 100}\n",
        "actuation.realtime_priority",
    ),
    "unknown motion": (
        GOOD + "hand: {frame: {position: [0, 0, 0]}}\nactuation: {motion: spin}\n",
        "actuation.motion",
    ),
    "bad contact name": (GOOD.replace("{name: c1,", "{name: 'c 1',"), "contacts[0].name"),
    "contacts not a list": (GOOD.split("contacts:")[0] + "contacts: {c1: 1}\n", "contacts"),
    "yaml tab indentation": ("name: t\n\tobject: 1\n", "YAML syntax error"),
    "bool as radius": (GOOD.replace("radius: 0.05", "radius: [1]"), "object.radius"),
}


@pytest.mark.parametrize("case", sorted(BAD), ids=str)
def test_bad_configs_name_the_field(tmp_path: Path, case: str) -> None:
    text, expected = BAD[case]
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_experiment(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message
    assert expected in message


def test_too_large_is_refused_before_parsing(tmp_path: Path) -> None:
    path = write(tmp_path, "# " + "x" * (1 << 20) + "\n")
    with pytest.raises(ConfigError, match="too large"):
        load_experiment(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_experiment(tmp_path / "nope.yaml")


def test_hand_model_resolution(tmp_path: Path) -> None:
    assert hand_model_path("utah_mit", tmp_path / "exp.yaml").name == "utah_mit.yaml"
    with pytest.raises(ConfigError, match="unknown hand model 'shadow'"):
        hand_model_path("shadow", tmp_path / "exp.yaml")


def test_schema_is_json_schema() -> None:
    schema = ExperimentConfig.model_json_schema()
    assert schema["additionalProperties"] is False
    assert {"name", "object", "contacts"} <= set(schema["required"])


# -- property-based fuzzing of the loader -----------------------------------------------------
_value = json_values(max_leaves=12, max_size=4)


def _paths(node: object, prefix: tuple[object, ...] = ()) -> list[tuple[object, ...]]:
    """Every path to a node of a parsed YAML document (mappings and lists)."""
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


_FIG10 = yaml.safe_load((CONFIGS / "fig10_four_fingers.yaml").read_text())
_FIG10["hand"]["model"] = str(hand_model_path("utah_mit"))  # loadable from a temporary directory
_PATHS = _paths(_FIG10)


def _outcome(path: Path) -> str:
    """'ok' or 'refused'; any other exception escapes and fails the test."""
    try:
        load_experiment(path)
    except ConfigError as exc:
        message = str(exc)
    else:
        return "ok"
    assert message.strip()
    assert "\n" not in message  # one line
    return "refused"


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.binary(max_size=400) | st.text(max_size=400).map(str.encode))
def test_any_bytes_are_refused_or_loaded(tmp_path: Path, data: bytes) -> None:
    _outcome(write(tmp_path, data, "fuzz.yaml"))


@settings(
    max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(where=st.sampled_from(_PATHS), value=_value)
@example(where=("contacts", 1, "start"), value={"\n": None})  # a key that is a line break
def test_a_mutated_field_is_refused_or_loaded(
    tmp_path: Path, where: tuple[object, ...], value: object
) -> None:
    doc = copy.deepcopy(_FIG10)
    node = doc
    for key in where[:-1]:
        node = node[key]  # type: ignore[index]
    node[where[-1]] = value  # type: ignore[index]
    path = write(tmp_path, yaml.safe_dump(doc), "mutated.yaml")
    if _outcome(path) == "ok":
        cfg = load_experiment(path)
        assert math.isfinite(cfg.object.radius)
        assert cfg.object.radius > 0
        assert all(
            x is None or math.isfinite(x) for c in cfg.contacts for x in (c.start.u_deg, c.start.v)
        )
