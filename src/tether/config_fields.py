"""Checks for fields of the TOML files a user writes (scene, cell, task library): each error names
the field by its dotted path, e.g. ``objects.bowl.mass: must be > 0, got -1.0``."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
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


def integer(v: Any, path: str, *, lo: int | None = None) -> int:
    """An int (booleans, which TOML keeps apart, refused; so are floats such as 2.0)."""
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(f"{path}: must be an integer, got {v!r}")
    if lo is not None and v < lo:
        raise ConfigError(f"{path}: must be >= {lo}, got {v}")
    return v


def vector(v: Any, n: int, path: str, *, positive: bool = False) -> tuple[float, ...]:
    """A list of exactly ``n`` finite numbers; an element's error names its index (``home[3]``)."""
    if not isinstance(v, list | tuple) or len(v) != n:
        raise ConfigError(f"{path}: must be a list of {n} numbers, got {v!r}")
    return tuple(number(x, f"{path}[{i}]", positive=positive) for i, x in enumerate(v))


def interval(v: Any, path: str, *, allow_point: bool = False) -> tuple[float, float]:
    """``[low, high]``. An extent (a surface's x, a shelf's width) must have ``low < high``; a range
    values are drawn from may be a single value (``allow_point``: a fixed yaw is ``[0, 0]``)."""
    lo, hi = vector(v, 2, path)
    if lo > hi or (lo == hi and not allow_point):
        op = "<=" if allow_point else "<"
        raise ConfigError(f"{path}: must be [low, high] with low {op} high, got [{lo}, {hi}]")
    return lo, hi


def color(v: Any, path: str) -> tuple[float, float, float]:
    """An RGB colour, each component in [0, 1]."""
    r, g, b = vector(v, 3, path)
    if any(x < 0 or x > 1 for x in (r, g, b)):
        raise ConfigError(f"{path}: colour components must be in [0, 1], got {[r, g, b]}")
    return r, g, b


def box(d: Any, path: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """A table ``{min = [x, y, z], max = [x, y, z]}`` (a workspace), each min below its max."""
    d = table(d, path)
    unknown(d, {"min", "max"}, path)
    lo = vector(required(d, "min", path), 3, f"{path}.min")
    hi = vector(required(d, "max", path), 3, f"{path}.max")
    for i, (a, b) in enumerate(zip(lo, hi, strict=True)):
        if a >= b:
            raise ConfigError(f"{path}.min[{i}]: must be below {path}.max[{i}] ({a} >= {b})")
    return lo, hi


def image_size(d: dict[str, Any], path: str) -> tuple[int, int]:
    """A camera table's ``width`` and ``height``: at least 16 pixels and even (H.264 needs both)."""
    width = integer(required(d, "width", path), f"{path}.width", lo=16)
    height = integer(required(d, "height", path), f"{path}.height", lo=16)
    if width % 2 or height % 2:
        raise ConfigError(f"{path}: width and height must be even (video encoding), got {width}x{height}")
    return width, height


def choice(v: Any, options: tuple[str, ...], path: str) -> str:
    if v not in options:
        raise ConfigError(f"{path}: must be one of {', '.join(options)}; got {v!r}")
    return str(v)


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """A TOML document; a syntax error names ``source`` (the file, or ``<tether>/NAME``)."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The TOML file at ``path``; ``what`` names it when it is missing (``cell config not found: ...``)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{what} not found: {p}")
    return parse_toml(p.read_text(), str(p))
