"""Checks for fields of the TOML files a user writes (scene, cell, task library): each error names
the field by its dotted path, e.g. ``objects.bowl.mass: must be > 0, got -1.0``."""

from __future__ import annotations

import math
from typing import Any

from tether.errors import ConfigError


def table(d: Any, path: str) -> dict[str, Any]:
    """``d`` itself, if it is a TOML table."""
    if not isinstance(d, dict):
        raise ConfigError(f"{path}: must be a table, got {type(d).__name__}")
    return d


def unknown(d: dict[str, Any], allowed: set[str], path: str) -> None:
    """Refuse fields outside ``allowed`` (a typo must not be silently ignored)."""
    extra = sorted(set(d) - allowed)
    if extra:
        where = f"{path}.{extra[0]}" if path else extra[0]
        raise ConfigError(f"{where}: unknown field (allowed: {', '.join(sorted(allowed))})")


def required(d: dict[str, Any], key: str, path: str) -> Any:
    if key not in d:
        raise ConfigError(f"{path + '.' if path else ''}{key}: missing required field")
    return d[key]


def number(v: Any, path: str, *, positive: bool = False, lo: float | None = None) -> float:
    """A float (TOML integers accepted, booleans not)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(f"{path}: must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ConfigError(f"{path}: must be finite, got {v}")
    if positive and v <= 0:
        raise ConfigError(f"{path}: must be > 0, got {v}")
    if lo is not None and v < lo:
        raise ConfigError(f"{path}: must be >= {lo}, got {v}")
    return v


def choice(v: Any, options: tuple[str, ...], path: str) -> str:
    if v not in options:
        raise ConfigError(f"{path}: must be one of {', '.join(options)}; got {v!r}")
    return str(v)
