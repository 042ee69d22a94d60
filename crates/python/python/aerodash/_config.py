"""Configuration arguments: a TOML file and ``key.path=value`` overrides, as the CLI's ``--config`` and ``--set``."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping
from typing import Any, Union

from ._native import AerodashError

ConfigPath = Union[str, "os.PathLike[str]"]
"""A path to a TOML configuration file."""

Overrides = Union[Mapping[str, Any], Iterable[str], None]
"""``{"task.seed": 3}`` or ``["task.seed=3"]``: the CLI's ``--set`` items."""


def _toml(key: str, value: Any) -> str:
    """``value`` as a TOML value; the error names ``key``."""
    if hasattr(value, "item") and callable(value.item) and not isinstance(value, (list, tuple)):
        try:
            value = value.item()  # numpy scalars
        except (TypeError, ValueError):
            pass
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {_toml(f'{key}.{k}', v)}" for k, v in value.items()) + " }"
    if isinstance(value, (list, tuple)) or (hasattr(value, "tolist") and callable(value.tolist)):
        items = value.tolist() if hasattr(value, "tolist") else value
        return "[" + ", ".join(_toml(f"{key}[{i}]", v) for i, v in enumerate(items)) + "]"
    raise AerodashError(f"{key}: cannot be written as a TOML value: {value!r} ({type(value).__name__})")


def overrides_list(overrides: Overrides) -> list[str]:
    """``overrides`` as ``key.path=value`` strings (the CLI's ``--set``), in order."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        return [f"{k}={_toml(str(k), v)}" for k, v in overrides.items()]
    if isinstance(overrides, str):
        return [overrides]
    items = list(overrides)
    for item in items:
        if not isinstance(item, str):
            raise AerodashError(f"overrides: expected a mapping or `key.path=value` strings, got {item!r}")
    return items
