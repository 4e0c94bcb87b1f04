"""The one settings mechanism: ``key=value`` overrides applied to a method's config dataclass.

Every method's hyperparameters are a (possibly nested) frozen dataclass. Settings arrive from a sweep file
or ``--set key=value`` already typed by YAML (``3``, ``1e-4``, ``false``, ``[64, 64]``); dotted keys address
nested configs (``hl.clip_ratio=0.3``). :func:`apply_settings` checks every name against the dataclass,
applies the values over a base (a preset) and validates the whole config once with pydantic, so a bad name
or value is one :class:`~reskill_bench.errors.UserError` line naming the setting.

Two conveniences for values typed on a command line: a comma-separated string fills a sequence field
(``hidden_sizes=64,64``), and ``none``/``null`` sets an optional field to None.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import typing
from collections.abc import Iterable, Mapping
from typing import Any

import pydantic
import yaml

from reskill_bench.errors import UserError, close_matches

__all__ = ["apply_settings", "check_setting_names", "parse_settings", "refuse_booleans",
           "setting_paths", "validate_settings"]


def _hints(cls: type) -> dict[str, Any]:
    try:
        hints = typing.get_type_hints(cls)
    except Exception:  # noqa: BLE001  (unresolvable annotations: no type to go by)
        hints = {}
    return {f.name: hints.get(f.name, Any) for f in dataclasses.fields(cls)}


def _dataclass_of(hint: Any) -> type | None:
    """The dataclass a field holds (``PPOConfig``), or None for a value field (unions of several are values)."""
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return hint
    return None


def setting_paths(cls: type, prefix: str = "") -> list[str]:
    """Every settable leaf of ``cls`` as a dotted path (``hl.clip_ratio``), in field order."""
    out: list[str] = []
    for name, hint in _hints(cls).items():
        sub = _dataclass_of(hint)
        out.extend(setting_paths(sub, f"{prefix}{name}.") if sub else [f"{prefix}{name}"])
    return out


def _accepts_bool(hint: Any) -> bool:
    if hint is bool or hint is Any:
        return True
    return any(_accepts_bool(a) for a in typing.get_args(hint))


def _accepts_none(hint: Any) -> bool:
    return hint is Any or type(None) in typing.get_args(hint)


def _is_sequence(hint: Any) -> bool:
    origin = typing.get_origin(hint)
    if origin in (tuple, list):
        return True
    return any(_is_sequence(a) for a in typing.get_args(hint) if a is not type(None))


def _number_type(hint: Any) -> type | None:
    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    for tp in (int, float):
        if tp in args:
            return tp
    return None


def _coerce_text(text: str, hint: Any) -> Any:
    """A string value for a typed field, as a command line types it."""
    low = text.strip().lower()
    if _accepts_none(hint) and low in ("none", "null", ""):
        return None
    if _is_sequence(hint):
        return [p.strip() for p in text.replace("x", ",").split(",") if p.strip()]
    number = _number_type(hint)
    if number is not None and not _accepts_bool(hint):
        try:
            value = float(text)
        except ValueError:
            return text  # pydantic names the expected type
        if number is int and math.isfinite(value) and value.is_integer():
            return int(value)  # "1e5" -> 100000
        return value if number is float else text
    return text


def refuse_booleans(method: str, config_class: type, values: Mapping[str, Any]) -> None:
    """A boolean for a numeric setting is a mistake (pydantic would read ``true`` as 1): a UserError.
    ``values`` may nest (a dict for a nested config)."""
    hints = _hints(config_class) if dataclasses.is_dataclass(config_class) else {}
    for key, value in values.items():
        hint = hints.get(key)
        if hint is None:
            continue
        sub = _dataclass_of(hint)
        if sub is not None and isinstance(value, Mapping):
            refuse_booleans(method, sub, value)
            continue
        seq = value if isinstance(value, (list, tuple)) else [value]
        if not _accepts_bool(hint) and any(isinstance(v, bool) for v in seq):
            raise UserError(f"method {method}: setting {key} expects {getattr(hint, '__name__', hint)}, "
                            f"got a boolean ({value!r})")


def check_setting_names(method: str, keys: Iterable[str], allowed: Iterable[str], also: str = "") -> None:
    """A UserError naming the first of ``keys`` that is not an ``allowed`` setting, with close matches;
    ``also`` is appended to the listed settings (e.g. ", sac.<field>")."""
    allowed = set(allowed)
    for key in keys:
        if key not in allowed:
            hint = close_matches(key, allowed)
            raise UserError(f"method {method} has no setting {key!r}"
                            + (f"; did you mean {', '.join(map(repr, hint))}?" if hint else "")
                            + f" (settings: {', '.join(sorted(allowed))}{also})")


def validate_settings(method: str, config_class: type, values: Mapping[str, Any]) -> Any:
    """``values`` (nested dicts for nested configs) validated and coerced into ``config_class``, once; a bad
    value is one UserError line."""
    refuse_booleans(method, config_class, values)
    try:
        return pydantic.TypeAdapter(config_class).validate_python(dict(values))
    except pydantic.ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err["loc"])
        raise UserError(f"method {method}: setting {loc}: {err['msg']}") from None


def config_identity(config: Any) -> Any:
    """A config as the nested dicts a trial's hash is taken over: ``dataclasses.asdict``, less every field
    marked ``metadata={"hash": "omit-default"}`` that holds its default. A setting added later that way (a
    SAC backend) leaves the hashes of trials from before it, which ran at its default, as they were."""
    if not dataclasses.is_dataclass(config):
        return config
    out = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if f.metadata.get("hash") == "omit-default" and value == _default(f):
            continue
        out[f.name] = config_identity(value) if dataclasses.is_dataclass(value) else copy.deepcopy(value)
    return out


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING


def _as_values(config: Any) -> dict[str, Any]:
    """A config instance as nested dicts of its fields (values untouched, unlike ``asdict``'s deep copy)."""
    return {f.name: _as_values(v) if dataclasses.is_dataclass(v := getattr(config, f.name)) else v
            for f in dataclasses.fields(config)}


def apply_settings(method: str, config_class: type, overrides: Mapping[str, Any],
                   base: Any = None, *, frozen: Iterable[str] = ()) -> Any:
    """``config_class`` built from ``base`` (an instance, a mapping of field values, or None for the defaults)
    with ``overrides`` applied.

    Keys are dotted field paths; ``frozen`` names paths no override may set (a preset's ``name``). Every name
    is checked before anything is validated, so the first unknown key is the error, with close matches.
    """
    if base is None:
        values: dict[str, Any] = {}
    elif dataclasses.is_dataclass(base):
        values = _as_values(base)
    else:
        values = {k: dict(v) if isinstance(v, Mapping) else v for k, v in base.items()}
    frozen = set(frozen)
    allowed = [p for p in setting_paths(config_class) if p not in frozen]
    for key, value in overrides.items():
        if key not in allowed:
            check_setting_names(method, [key], allowed)
        *groups, leaf = key.split(".")
        node, cls = values, config_class
        for group in groups:
            node = node.setdefault(group, {})
            cls = _dataclass_of(_hints(cls)[group])
        hint = _hints(cls)[leaf]
        node[leaf] = _coerce_text(value, hint) if isinstance(value, str) else value
    return validate_settings(method, config_class, values)


def parse_settings(pairs: list[str] | None) -> dict[str, Any]:
    """``--set key=value`` pairs (the command-line boundary); values are parsed as YAML scalars (``3``, ``1e-4``,
    ``false``, ``none`` -> "none"), typed against the config later by :func:`apply_settings`."""
    out: dict[str, Any] = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise UserError(f"--set expects key=value, got {pair!r}")
        if key.strip() in out:
            raise UserError(f"--set {key.strip()} is given twice")
        try:
            parsed = yaml.safe_load(value) if value else ""
        except yaml.YAMLError:
            parsed = value
        out[key.strip()] = parsed
    return out
