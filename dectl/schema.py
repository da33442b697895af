"""Typed, range-checked config schemas (docs/ARCHITECTURE.md "Config composes, code computes").

Every config group option (an environment, an algorithm, a logger, a budget) is a dataclass whose fields are declared
with :func:`param`: a default, a one-line help text and an allowed range. :func:`build` merges a user's mapping into
the dataclass — an unknown key or a wrong type is refused by OmegaConf — then checks every range and raises
:class:`ConfigError` with one sentence naming the key and what is allowed. A schema that renamed a field lists
the old names in ``aliases`` (old name → new name); :func:`build` accepts them (see :func:`renamed`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration that cannot run; the message is one sentence for the user."""


def param(default: Any = dataclasses.MISSING, help: str = "", *, ge=None, gt=None, le=None, lt=None,
          choices=None, factory=None):
    """A schema field with a help text and an allowed range (``ge``/``gt``/``le``/``lt``, or ``choices``)."""
    meta = {"help": help, "ge": ge, "gt": gt, "le": le, "lt": lt, "choices": choices}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def prob(default: float, help: str = ""):
    """A probability field: a float in [0, 1]."""
    return param(default, help, ge=0.0, le=1.0)


def _range_text(meta: Mapping) -> str:
    if meta.get("choices") is not None:
        return "one of " + ", ".join(map(str, meta["choices"]))
    parts = []
    for key, sym in (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<")):
        if meta.get(key) is not None:
            parts.append(f"{sym} {meta[key]}")
    return " and ".join(parts)


def check_ranges(obj: Any, prefix: str) -> None:
    """Raise ConfigError for the first field of dataclass ``obj`` outside its declared range."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        meta = f.metadata
        if value is None or isinstance(value, bool) or not meta:
            continue
        key = f"{prefix}.{f.name}" if prefix else f.name
        choices = meta.get("choices")
        if choices is not None:
            if value not in choices:
                raise ConfigError(f"{key} must be {_range_text(meta)} (got {value!r}).")
            continue
        bad = (
            (meta.get("ge") is not None and value < meta["ge"])
            or (meta.get("gt") is not None and value <= meta["gt"])
            or (meta.get("le") is not None and value > meta["le"])
            or (meta.get("lt") is not None and value >= meta["lt"])
        )
        if bad:
            raise ConfigError(f"{key} must be {_range_text(meta)} (got {value!r}).")
    post = getattr(obj, "check", None)
    if callable(post):
        post(prefix)


def renamed(schema: type, values: Mapping, prefix: str) -> dict:
    """``values`` with the old names of ``schema.aliases`` (old → new) given as their new names. An old name holding
    null is dropped (the composed config lists it, null, so that the command line accepts it)."""
    values = dict(values)
    for old, new in getattr(schema, "aliases", {}).items():
        value = values.pop(old, None)
        if value is None:
            continue
        if values.get(new) is not None:
            raise ConfigError(f"{prefix}.{old} is the earlier name of {prefix}.{new}: set only one of them.")
        values[new] = value
    return values


def build(schema: type[T], values: Mapping | None, prefix: str) -> T:
    """Merge ``values`` into ``schema`` (types and keys checked), then check ranges; return the dataclass."""
    base = OmegaConf.structured(schema)
    try:
        merged = OmegaConf.merge(base, OmegaConf.create(renamed(schema, values or {}, prefix)))
        obj = OmegaConf.to_object(merged)
    except OmegaConfBaseException as err:
        key = str(getattr(err, "full_key", None) or getattr(err, "key", None) or "?")
        name = f"{prefix}.{key}" if prefix else key
        allowed = ", ".join(f.name for f in dataclasses.fields(schema))
        msg = str(err).splitlines()[0]
        if "not in" in msg or "Key" in msg and "not" in msg:
            where = f"'{prefix}'" if prefix else "the top-level config"
            raise ConfigError(f"{name} is not an option of {where} (allowed: {allowed}).") from None
        field_name = key.split("[")[0].split(".")[0]
        expected = next((f.type for f in dataclasses.fields(schema) if f.name == field_name), "?")
        raise ConfigError(f"{name} has the wrong type: {msg} (expected {expected}).") from None
    check_ranges(obj, prefix)
    return obj
