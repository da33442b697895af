"""Objects named in a config by an import path ``module:attribute`` (an external environment's factory, an
observation map, a fixed policy)."""

from __future__ import annotations

import importlib

from dectl.schema import ConfigError


def load_object(spec: str, key: str):
    """The object ``module:attr.sub`` names; ``key`` is the config key that gave it (for the error message)."""
    module_name, sep, attr = str(spec).partition(":")
    if not sep or not module_name or not attr:
        raise ConfigError(f"{key} must be an import path 'module:callable' (got {spec!r}).")
    try:
        obj = importlib.import_module(module_name)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError, ValueError) as err:
        raise ConfigError(f"{key} {spec!r} cannot be imported: {err}.") from None
    return obj
