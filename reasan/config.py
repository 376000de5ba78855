"""Dataclass configs: dotted-key overrides from the CLI and round trips through plain dicts."""

from __future__ import annotations

import ast
import dataclasses
import difflib
from typing import Any

from reasan.errors import ReasanError


def flat_keys(cfg: Any, prefix: str = "") -> list[str]:
    """Every leaf field of a (nested) dataclass as a dotted key."""
    keys = []
    for field in dataclasses.fields(cfg):
        value = getattr(cfg, field.name)
        key = f"{prefix}{field.name}"
        keys.extend(flat_keys(value, key + ".") if dataclasses.is_dataclass(value) else [key])
    return keys


def _parse_value(text: str, current: Any, key: str) -> Any:
    lowered = text.strip().lower()
    if isinstance(current, bool):
        if lowered in ("true", "1", "yes", "on"):
            return True
        if lowered in ("false", "0", "no", "off"):
            return False
        raise ReasanError(f"--set {key}={text}: expected true or false")
    if isinstance(current, str) or current is None:
        return None if lowered in ("none", "null") else text
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError):
        raise ReasanError(f"--set {key}={text}: cannot parse {text!r} as {type(current).__name__}") from None
    if isinstance(current, float) and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if isinstance(current, tuple) and isinstance(value, (tuple, list)):
        if not current:  # an empty default (a list of any length, e.g. per-action weights) takes numbers
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                raise ReasanError(f"--set {key}={text}: expected numbers")
            return tuple(float(v) for v in value)
        if len(value) != len(current):
            raise ReasanError(f"--set {key}={text}: expected {len(current)} values, got {len(value)}")
        return tuple(type(c)(v) if isinstance(c, float) else v for c, v in zip(current, value))
    if type(value) is not type(current):
        raise ReasanError(f"--set {key}={text}: expected {type(current).__name__}, got {type(value).__name__}")
    return value


def apply_overrides(cfg: Any, overrides: list[str], root_name: str = "") -> Any:
    """Apply ``key=value`` strings (dotted keys into nested dataclasses) to cfg in place; return cfg."""
    for item in overrides:
        if "=" not in item:
            raise ReasanError(f"--set {item!r}: expected key=value, e.g. rewards.alive=0.5")
        key, text = item.split("=", 1)
        key = key.strip()
        if root_name and key.startswith(root_name + "."):
            key = key[len(root_name) + 1:]
        valid = flat_keys(cfg)
        if key not in valid:
            close = difflib.get_close_matches(key, valid, n=3, cutoff=0.5)
            hint = f"closest: {', '.join(close)}" if close else "run with --list-keys to see them all"
            raise ReasanError(f"unknown config key {key!r}; {hint}")
        *parents, leaf = key.split(".")
        target = cfg
        for name in parents:
            target = getattr(target, name)
        setattr(target, leaf, _parse_value(text, getattr(target, leaf), key))
    return cfg


def to_dict(cfg: Any) -> dict:
    return dataclasses.asdict(cfg)


def from_dict(cls: type, data: dict) -> Any:
    """Rebuild a nested dataclass from ``to_dict`` output; unknown keys are an error."""
    kwargs = {}
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for name, value in data.items():
        if name not in fields:
            raise ReasanError(f"config key {name!r} is not a field of {cls.__name__}; the checkpoint is from another version")
        default = fields[name].default_factory() if fields[name].default_factory is not dataclasses.MISSING else fields[name].default
        if dataclasses.is_dataclass(default):
            value = from_dict(type(default), value)
        elif isinstance(default, tuple):
            value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)
