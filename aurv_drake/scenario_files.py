"""Scenario files: plain data and YAML for the scenario dataclasses of :mod:`aurv_drake.scenarios`.

A file names its type (``scenario: fig9_circle_3d``) and overrides any
field; unknown keys, duplicate keys, wrong types and out-of-range values are
rejected with a :class:`~aurv_drake.scenarios.ScenarioError` naming the
field, before any work is done.
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from pathlib import Path
from typing import Any, Mapping

__all__ = ["scenario_from_dict", "scenario_to_dict", "load_scenario", "dump_scenario"]


def _types():
    from aurv_drake.scenarios import SCENARIO_TYPES, ScenarioError

    return SCENARIO_TYPES, ScenarioError


def _build(cls, data, path: str):
    SCENARIO_TYPES, ScenarioError = _types()
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{path} must be a mapping of fields, got {data!r}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted((key for key in data if key not in names), key=str)
    if unknown:
        raise ScenarioError(f"{path}: unknown field(s) {unknown}; valid fields: {sorted(names)}")
    hints = typing.get_type_hints(cls)
    values = {}
    for key, value in data.items():
        kind = hints[key]
        if dataclasses.is_dataclass(kind):
            values[key] = _build(kind, value, f"{path}.{key}")
        else:
            values[key] = value
    try:
        return cls(**values)
    except ScenarioError as error:
        message = str(error)
        # Re-root the message at the outermost owner (e.g. CircleScenario.fins.max_angle_rad).
        if path != cls.__name__ and message.startswith(cls.__name__ + "."):
            message = path + message[len(cls.__name__):]
        raise ScenarioError(message) from None
    except ValueError as error:  # FinLimits validates with ValueError
        message = str(error)
        if message.startswith(cls.__name__ + "."):
            message = path + message[len(cls.__name__):]
        raise ScenarioError(message) from None


def scenario_from_dict(data: Mapping[str, Any], cls: type | None = None):
    """Build a scenario from plain data.

    ``data["scenario"]`` names the type (a key of :data:`SCENARIO_TYPES`)
    unless ``cls`` is given.  Missing fields take their defaults.

    Raises
    ------
    ScenarioError
        Unknown scenario name or field, wrong type, out-of-range value.
    """
    SCENARIO_TYPES, ScenarioError = _types()
    data = dict(data)
    name = data.pop("scenario", None)
    if cls is None:
        if not isinstance(name, str) or name not in SCENARIO_TYPES:
            raise ScenarioError(f"'scenario' must be one of {sorted(SCENARIO_TYPES)}, got {name!r}")
        cls = SCENARIO_TYPES[name]
    elif name is not None and name != cls.name:
        raise ScenarioError(f"'scenario: {name}' does not match the requested type {cls.__name__}")
    return _build(cls, data, cls.__name__)


def _plain(value):
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def scenario_to_dict(scenario) -> dict:
    """Plain data (``scenario`` key + every field) that :func:`scenario_from_dict` reads back."""
    return {"scenario": scenario.name, **_plain(scenario)}


def load_scenario(source: str | Path, cls: type | None = None):
    """Load a scenario from a YAML file path (or a YAML string containing a newline)."""
    SCENARIO_TYPES, ScenarioError = _types()
    import yaml

    text = source
    where = "scenario"
    if isinstance(source, Path) or "\n" not in str(source):
        where = str(source)
        try:
            text = Path(source).read_text(encoding="utf-8")
        except UnicodeDecodeError as error:
            raise ScenarioError(f"{where}: not UTF-8 text (byte {error.object[error.start]:#04x} at offset "
                                f"{error.start})") from None
    try:
        data = yaml.load(text, Loader=_scenario_loader())
    except yaml.YAMLError as error:
        raise ScenarioError(f"invalid YAML: {error}") from None
    if not isinstance(data, Mapping):
        raise ScenarioError(f"a scenario file must hold a mapping, got {type(data).__name__}")
    return scenario_from_dict(data, cls)


@functools.lru_cache(maxsize=1)
def _scenario_loader():
    """A safe YAML loader that reads ``1e9`` as a number (YAML 1.2 floats) and rejects duplicate keys."""
    import re
    from collections.abc import Hashable

    import yaml

    class Loader(yaml.SafeLoader):
        def construct_mapping(self, node, deep=False):
            ScenarioError = _types()[1]
            if isinstance(node, yaml.MappingNode):
                self.flatten_mapping(node)
                seen = set()
                for key_node, _ in node.value:
                    key = self.construct_object(key_node, deep=deep)
                    line = key_node.start_mark.line + 1
                    if not isinstance(key, Hashable):
                        raise ScenarioError(f"line {line}: a key must be a plain name, got {key!r}")
                    if key in seen:
                        raise ScenarioError(f"line {line}: duplicate key {key!r}")
                    seen.add(key)
            return super().construct_mapping(node, deep=deep)

    # PyYAML follows YAML 1.1, where a float needs a dot ("1e9" would be a string).
    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
        list("-+0123456789."))
    return Loader


def dump_scenario(scenario) -> str:
    """YAML text of a scenario (round-trips through :func:`load_scenario`)."""
    import yaml

    return yaml.safe_dump(scenario_to_dict(scenario), sort_keys=False, allow_unicode=True)


