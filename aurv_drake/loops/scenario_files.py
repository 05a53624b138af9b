"""Scenario files: plain data and YAML for the scenario dataclasses of :mod:`aurv_drake.loops.scenarios`.

A file names its type (``scenario: fig9_circle_3d``) and overrides any
field; unknown keys, duplicate keys, wrong types and out-of-range values are
rejected with a :class:`~aurv_drake.loops.scenarios.ScenarioError` naming the
field, before any work is done.

A file is bounded before it is parsed and while it is composed (the limits
are the ``MAX_YAML_*`` constants of :mod:`aurv_drake.loops.scenarios`): its size
from the file system (at most :data:`~aurv_drake.loops.scenarios.MAX_YAML_BYTES`,
and never more than that is read), then, node by node as PyYAML composes the
document and before any Python value is constructed, the nesting depth, the
number of ``*alias`` uses, the number of nodes with every alias expanded (the
"billion laughs" file is a few hundred bytes with 9 levels of 9 aliases: 3.5e9
strings) and the length of each scalar; once composed, the nesting with the
aliases expanded (and no node inside itself).
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from pathlib import Path
from typing import Any, Mapping

__all__ = ["scenario_from_dict", "scenario_to_dict", "load_scenario", "dump_scenario"]


def _types():
    from aurv_drake.loops.scenarios import SCENARIO_TYPES, ScenarioError

    return SCENARIO_TYPES, ScenarioError


def _short(value) -> str:
    from aurv_drake.loops.scenarios import short_repr

    return short_repr(value)


def _build(cls, data, path: str):
    SCENARIO_TYPES, ScenarioError = _types()
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{path} must be a mapping of fields, got {_short(data)}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted((key for key in data if key not in names), key=str)
    if unknown:
        raise ScenarioError(f"{path}: unknown field(s) {_short(unknown)}; valid fields: {sorted(names)}")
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
            raise ScenarioError(f"'scenario' must be one of {sorted(SCENARIO_TYPES)}, got {_short(name)}")
        cls = SCENARIO_TYPES[name]
    elif name is not None and name != cls.name:
        raise ScenarioError(f"'scenario: {_short(name)}' does not match the requested type {cls.__name__}")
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


def _read_bounded(path: Path, where: str) -> str:
    """The text of ``path``: refused from its size before it is read (and never more than the limit read,
    for a file that grows or a device that reports no size)."""
    from aurv_drake.loops.scenarios import MAX_YAML_BYTES

    ScenarioError = _types()[1]
    limit_text = f"the limit of {MAX_YAML_BYTES:,} bytes ({MAX_YAML_BYTES / 2**20:g} MiB, MAX_YAML_BYTES)"
    size = path.stat().st_size
    if size > MAX_YAML_BYTES:
        raise ScenarioError(f"{where}: the file has {size:,} bytes, more than {limit_text}; not read")
    with path.open("rb") as stream:
        data = stream.read(MAX_YAML_BYTES + 1)
    if len(data) > MAX_YAML_BYTES:
        raise ScenarioError(f"{where}: the file has more than {limit_text}; not parsed")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ScenarioError(f"{where}: not UTF-8 text (byte {error.object[error.start]:#04x} at offset "
                            f"{error.start})") from None


def load_scenario(source: str | Path, cls: type | None = None):
    """Load a scenario from a YAML file path (or a YAML string containing a newline).

    Raises
    ------
    ScenarioError
        As :func:`scenario_from_dict`, and for a file or text over the ``MAX_YAML_*`` limits of
        :mod:`aurv_drake.loops.scenarios` (size, nesting depth, aliases, expanded size, scalar length),
        invalid YAML or text that is not UTF-8.
    """
    from aurv_drake.loops.scenarios import MAX_YAML_BYTES

    SCENARIO_TYPES, ScenarioError = _types()
    import yaml

    text = source
    where = "scenario"
    if isinstance(source, Path) or "\n" not in str(source):
        where = str(source)
        text = _read_bounded(Path(source), where)
    elif len(text) > MAX_YAML_BYTES or len(text.encode("utf-8", "surrogatepass")) > MAX_YAML_BYTES:
        raise ScenarioError(f"{where}: the YAML text has more than the limit of {MAX_YAML_BYTES:,} bytes "
                            f"({MAX_YAML_BYTES / 2**20:g} MiB, MAX_YAML_BYTES); not parsed")
    loader = _scenario_loader()(text)
    loader.where = where
    try:
        data = loader.get_single_data()
    except yaml.YAMLError as error:
        raise ScenarioError(f"invalid YAML: {error}") from None
    except ScenarioError:
        raise
    except (ValueError, TypeError, OverflowError) as error:  # a constructor's (timestamps, ...)
        raise ScenarioError(f"{where}: invalid YAML value: {_short(str(error))}") from None
    finally:
        loader.dispose()
    if not isinstance(data, Mapping):
        raise ScenarioError(f"a scenario file must hold a mapping, got {type(data).__name__}")
    return scenario_from_dict(data, cls)


def _node_label(parent, index) -> str:
    import yaml

    if isinstance(index, yaml.ScalarNode):
        return f".{index.value}" if len(index.value) <= 40 else f".{index.value[:37]}..."
    if isinstance(index, int):
        return f"[{index}]"
    if isinstance(parent, yaml.MappingNode):
        return ".<key>"
    return ""


def _expanded(root):
    """(nodes, depth) of the composed node ``root`` with every alias expanded, each capped just above its
    limit; computed once per distinct node (aliases share nodes), without recursion.

    Raises ScenarioError for a recursive alias (a node inside itself)."""
    import yaml

    from aurv_drake.loops.scenarios import MAX_YAML_NODES, ScenarioError

    def children(node):
        if isinstance(node, yaml.SequenceNode):
            return node.value
        if isinstance(node, yaml.MappingNode):
            return [item for pair in node.value for item in pair]
        return ()

    done: dict[int, tuple[int, int]] = {}
    active: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, leaving = stack.pop()
        key = id(node)
        if leaving:
            kids = children(node)
            nodes = min(1 + sum(done[id(k)][0] for k in kids), MAX_YAML_NODES + 1)
            depth = 1 + max((done[id(k)][1] for k in kids), default=0)
            done[key] = (nodes, depth)
            active.discard(key)
            continue
        if key in done:
            continue
        if key in active:
            raise ScenarioError(f"line {node.start_mark.line + 1}: a recursive alias (a node inside itself)")
        active.add(key)
        stack.append((node, True))
        stack.extend((kid, False) for kid in children(node))
    return done


@functools.lru_cache(maxsize=1)
def _scenario_loader():
    """A safe YAML loader that reads ``1e9`` as a number (YAML 1.2 floats), rejects duplicate keys and
    enforces the ``MAX_YAML_*`` limits of :mod:`aurv_drake.loops.scenarios` while composing (module docstring)."""
    import re
    from collections.abc import Hashable

    import yaml

    from aurv_drake.loops import scenarios as limits

    class Loader(yaml.SafeLoader):
        where = "scenario"

        def __init__(self, stream):
            super().__init__(stream)
            self._path: list[str] = []
            self._aliases = 0
            self._nodes = 0

        def _refuse(self, message: str, event) -> None:
            ScenarioError = _types()[1]
            field = "".join(self._path).lstrip(".") or "the document"
            if len(field) > 60:
                field = field[:57] + "..."
            raise ScenarioError(f"{self.where}, line {event.start_mark.line + 1}, {field}: {message}")

        def compose_node(self, parent, index):
            self._path.append(_node_label(parent, index))
            try:
                event = self.peek_event()
                if len(self._path) > limits.MAX_YAML_DEPTH:
                    self._refuse(f"nesting deeper than the limit of {limits.MAX_YAML_DEPTH} levels "
                                 "(MAX_YAML_DEPTH)", event)
                if isinstance(event, yaml.AliasEvent):
                    self._aliases += 1
                    if self._aliases > limits.MAX_YAML_ALIASES:
                        self._refuse(f"alias *{event.anchor[:30]} is one of more than the limit of "
                                     f"{limits.MAX_YAML_ALIASES} aliases per file (MAX_YAML_ALIASES)", event)
                    anchored = self.anchors.get(event.anchor)
                    if anchored is not None:      # the alias stands for the whole anchored node
                        self._nodes += _expanded(anchored)[id(anchored)][0]
                else:
                    self._nodes += 1
                    if isinstance(event, yaml.ScalarEvent) and len(event.value) > limits.MAX_YAML_SCALAR_CHARS:
                        self._refuse(f"a scalar of {len(event.value):,} characters ({_short(event.value)}): "
                                     f"more than the limit of {limits.MAX_YAML_SCALAR_CHARS} "
                                     "(MAX_YAML_SCALAR_CHARS)", event)
                if self._nodes > limits.MAX_YAML_NODES:
                    self._refuse(f"the file has more than the limit of {limits.MAX_YAML_NODES:,} nodes "
                                 "(MAX_YAML_NODES), its aliases expanded", event)
                return super().compose_node(parent, index)
            finally:
                self._path.pop()

        def compose_document(self):
            node = super().compose_document()
            if node is not None:
                sizes = _expanded(node)                  # also refuses a recursive alias
                if sizes[id(node)][1] > limits.MAX_YAML_DEPTH:
                    field = "the document"
                    if isinstance(node, yaml.MappingNode) and node.value:     # name the deepest field
                        key = max(node.value, key=lambda pair: sizes[id(pair[1])][1])[0]
                        field = key.value[:40] if isinstance(key, yaml.ScalarNode) else "a key"
                    ScenarioError = _types()[1]
                    raise ScenarioError(f"{self.where}, {field}: with its aliases expanded the file nests deeper "
                                        f"than the limit of {limits.MAX_YAML_DEPTH} levels (MAX_YAML_DEPTH)")
            return node

        def construct_mapping(self, node, deep=False):
            ScenarioError = _types()[1]
            if isinstance(node, yaml.MappingNode):
                self.flatten_mapping(node)
                seen = set()
                for key_node, _ in node.value:
                    key = self.construct_object(key_node, deep=deep)
                    line = key_node.start_mark.line + 1
                    if not isinstance(key, Hashable):
                        raise ScenarioError(f"line {line}: a key must be a plain name, got {_short(key)}")
                    if key in seen:
                        raise ScenarioError(f"line {line}: duplicate key {_short(key)}")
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


