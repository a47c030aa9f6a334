"""Generic configuration tooling: nested frozen dataclasses from and to dicts, dotted ``key=value``
overrides with type coercion and did-you-mean suggestions, and strict YAML reading. It knows nothing of
the simulator's parameters (:mod:`thz_uav.params` holds the schema and its validation)."""
from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the field and the fix."""



def to_dict(obj: Any) -> dict:
    """Nested plain dict of a (nested) frozen dataclass."""
    return dataclasses.asdict(obj)


def _field_types(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def dotted_keys(cls: type, prefix: str = "") -> list[str]:
    """All leaf keys of a nested dataclass type, dotted: ``channel.absorption_per_m``."""
    keys = []
    for name, tp in _field_types(cls).items():
        if dataclasses.is_dataclass(tp):
            keys += dotted_keys(tp, prefix + name + ".")
        else:
            keys.append(prefix + name)
    return keys


def _unknown_key(key: str, cls: type) -> ConfigError:
    valid = dotted_keys(cls)
    close = difflib.get_close_matches(key, valid, n=1, cutoff=0.5)
    if not close:  # also try matching the last component alone
        leaf = key.rsplit(".", 1)[-1]
        by_leaf = {k.rsplit(".", 1)[-1]: k for k in valid}
        close = [by_leaf[m] for m in difflib.get_close_matches(leaf, list(by_leaf), n=1, cutoff=0.6)]
    hint = f"; did you mean '{close[0]}'?" if close else f"; valid keys: {', '.join(valid)}"
    return ConfigError(f"unknown configuration key '{key}'{hint}")


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """Convert a YAML or command-line value to the field's type, or say what is wrong."""
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:  # Optional[X], X | None
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            return None
        tp = args[0]
        origin = typing.get_origin(tp)
    if isinstance(value, str) and tp is not str:
        try:
            value = load_yaml_text(value)
        except yaml.YAMLError as exc:
            raise ConfigError(f"{key}: cannot parse '{value}': {exc}") from None
    try:
        if tp is bool:
            if not isinstance(value, bool):
                raise TypeError
            return value
        if tp is int:
            if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
                raise TypeError
            return int(value)
        if tp is float:
            if isinstance(value, bool):
                raise TypeError
            return float(value)
        if tp is str:
            return str(value)
        if origin in (tuple, Sequence, list) or tp in (tuple, list):
            inner = (typing.get_args(tp) or (Any,))[0]
            if isinstance(value, (int, float, str)):
                value = [value]
            return tuple(value if inner is Any else _coerce(v, inner, key) for v in value)
    except (TypeError, ValueError):
        name = getattr(tp, "__name__", str(tp))
        raise ConfigError(f"{key}: expected {name}, got {value!r}") from None
    return value


def from_dict(cls: type, data: Mapping[str, Any] | None, prefix: str = "", root: type | None = None) -> Any:
    """Build a nested dataclass from a nested dict; unknown keys are refused with a suggestion."""
    root = root or cls
    data = dict(data or {})
    types = _field_types(cls)
    kwargs = {}
    for key, value in data.items():
        if key not in types:
            raise _unknown_key(prefix + key, root)
        tp = types[key]
        if dataclasses.is_dataclass(tp):
            if not isinstance(value, Mapping):
                raise ConfigError(f"{prefix + key}: expected a section (mapping), got {value!r}")
            kwargs[key] = from_dict(tp, value, prefix + key + ".", root)
        else:
            kwargs[key] = _coerce(value, tp, prefix + key)
    return cls(**kwargs)


def parse_overrides(items: Sequence[str]) -> dict[str, str]:
    """``["a.b=1", "c=x"]`` -> ``{"a.b": "1", "c": "x"}``; a malformed item is refused."""
    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"override '{item}' is not of the form key=value (e.g. channel.absorption_per_m=0.01)")
        key, value = item.split("=", 1)
        out[key.strip()] = value.strip()
    return out


def apply_overrides(obj: Any, overrides: Mapping[str, Any], prefix: str = "", root: type | None = None) -> Any:
    """Copy of a nested frozen dataclass with dotted-key overrides applied (values coerced)."""
    root = root or type(obj)
    nested: dict[str, dict[str, Any]] = {}
    direct: dict[str, Any] = {}
    types = _field_types(type(obj))
    for key, value in overrides.items():
        head, _, rest = key.partition(".")
        if head not in types:
            raise _unknown_key(prefix + key, root)
        if dataclasses.is_dataclass(types[head]):
            if not rest:
                raise ConfigError(f"'{prefix + key}' is a section; set one of its keys, e.g. {dotted_keys(types[head], prefix + head + '.')[0]}=...")
            nested.setdefault(head, {})[rest] = value
        else:
            if rest:
                raise _unknown_key(prefix + key, root)
            direct[head] = _coerce(value, types[head], prefix + key)
    for head, sub in nested.items():
        direct[head] = apply_overrides(getattr(obj, head), sub, prefix + head + ".", root)
    return dataclasses.replace(obj, **direct)


MAX_CONFIG_BYTES = 1 << 20
"""The largest config file read (1 MiB; the presets are a few kB): a file is data of bounded size."""

MAX_CONFIG_DEPTH = 16
"""The deepest nesting of sections and lists in a config file (the presets nest 3 deep)."""


class _StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping (YAML's last-wins hides typos), anchors
    and aliases (``&a``/``*a``: a few lines of them expand to billions of entries, the "billion laughs"), and
    nesting deeper than :data:`MAX_CONFIG_DEPTH`; each refusal carries the line it is on."""

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or event.anchor is not None:
            kind = "alias '*" if isinstance(event, yaml.AliasEvent) else "anchor '&"
            raise yaml.composer.ComposerError(None, None, f"{kind}{event.anchor}': anchors and aliases are refused "
                                              "in config files (write the value out)", event.start_mark)
        depth = getattr(self, "_depth", 0)
        if depth >= MAX_CONFIG_DEPTH and isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            raise yaml.composer.ComposerError(None, None, f"nested more than {MAX_CONFIG_DEPTH} levels deep",
                                              event.start_mark)
        self._depth = depth + 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth = depth


def _unique_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(None, None, f"key '{key}' is given twice", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _unique_mapping)


def load_yaml_text(text: str) -> Any:
    """A YAML value from text, under the same rules as a config file (no tags, anchors or aliases, each key
    once, bounded nesting); raises ``yaml.YAMLError``."""
    return yaml.load(text, Loader=_StrictLoader)


def read_yaml(path: str | Path) -> dict:
    """A config file as a dict: plain YAML only (no tags, no anchors or aliases, each key once, at most
    :data:`MAX_CONFIG_BYTES` and :data:`MAX_CONFIG_DEPTH` levels); any problem is a ConfigError naming the
    file (and the line)."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)  # never more, whatever the file (or device) is
        if len(raw) > MAX_CONFIG_BYTES:
            raise ConfigError(f"{path}: larger than {MAX_CONFIG_BYTES // 1024} KiB, the most a config file may "
                              "be; a config is a short YAML text file")
        data = load_yaml_text(raw.decode("utf-8")) or {}
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a text file in UTF-8 (byte {exc.start}); a config is a YAML text file") from None
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f" at line {where.line + 1}, column {where.column + 1}" if where is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}: invalid YAML{line}: {problem} (indent with spaces, close every bracket; "
                          "no !tags, no &anchors or *aliases)") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of sections at the top level")
    return data
