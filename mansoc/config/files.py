"""Reading YAML files that must be configs, and pydantic's errors as one line.

Files are refused before any work starts when they are not UTF-8 text, too large to be a config,
empty, not a YAML mapping, or repeat a key. Every failure is a :class:`~mansoc.errors.ConfigError`
whose text is one line naming the file and the field.
"""

from __future__ import annotations

from collections.abc import Hashable
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from mansoc.domain.objects import SHAPES
from mansoc.errors import ConfigError

__all__ = ["MAX_CONFIG_BYTES", "read_yaml_mapping", "validation_error"]

MAX_CONFIG_BYTES = 1 << 20
"""Files larger than this (1 MiB) are not configs."""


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
        elif item in SHAPES and parts:
            continue  # discriminated-union tag, not a user-visible field
        else:
            name = str(item)
            if not name.isprintable() or not name or any(c in name for c in " .[]"):
                name = repr(name)  # an odd key still names itself on one line
            parts.append(("." if parts else "") + name)
    return "".join(parts) or "(top level)"


def validation_error(exc: ValidationError, path: str) -> ConfigError:
    """The first of pydantic's errors as a ConfigError naming the field — an unknown key before
    anything else (a misspelt required key is both, and the spelling is the news) — and what
    the next one is, on the same line."""
    errors = sorted(exc.errors(include_url=False), key=lambda e: e["type"] != "extra_forbidden")
    field, msg = _describe(errors[0])
    more = ""
    if len(errors) > 1:
        second_field, second = _describe(errors[1])
        others = f" and {len(errors) - 2} more" if len(errors) > 2 else ""
        more = f" (also {second_field}: {second}{others})"
    return ConfigError(msg + more, path=path, field=field)


def _describe(error: Any) -> tuple[str, str]:
    field = _field_path(tuple(error["loc"]))
    msg = str(error["msg"]).replace("Value error, ", "")
    if error["type"] == "extra_forbidden":
        msg = "unknown key"
    elif error["type"] == "missing":
        msg = "required key is missing"
    elif error["type"] == "finite_number":
        msg = "must be a finite number"
    return field, " ".join(msg.split())
