"""The settings of a play run: a dataclass whose defaults are also the CLI's, saved in the run.

A run folder keeps the settings it was started with (``play_config.json``). Resuming with other
settings would silently mix two experiments in one log, so it is an error naming each field
that differs, unless the caller explicitly allows it (``tether play --allow-changed``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from tether.correspondence.registry import default_matcher
from tether.errors import ConfigError

CONFIG_NAME = "play_config.json"
# settings that may change between sessions of one run: how long it goes on, and where it lives
RESUMABLE = frozenset({"attempts", "out"})


@dataclass(frozen=True)
class SpreadConfig:
    """How play chooses drop-off spots with ``spread_dropoffs`` (see :mod:`tether.play.spread`)."""

    candidates: int = 8  # best-candidate sampling: draws per choice (1 = uniform in the box)
    margin_m: float = 0.03  # gap between the set-down object and any other one, beyond both radii
    # a spot stays this close to the warped demo's own: a demo stretched further reaches places its
    # pose cannot (measured: shifted 7-16 cm to the fruit zone's far edge, the hand met the shelf's
    # board and let the pineapple drop from 10 cm in 3 of 150 attempts)
    max_shift_m: float = 0.05
    # surfaces where play chooses the spot; on a shelf the hand reaches in level between boards, so a
    # neighbour needs a lane wider than the objects, which this free-spot test does not model: there
    # each warped demo keeps its own spot (and its drop-off check)
    surfaces: tuple[str, ...] = ("table",)

    def __post_init__(self) -> None:
        if self.candidates < 1:
            raise ConfigError(f"spread.candidates: must be >= 1, got {self.candidates}")
        if self.margin_m < 0 or self.max_shift_m < 0:
            raise ConfigError(f"spread: margin_m and max_shift_m must be >= 0, got {self.margin_m}, "
                              f"{self.max_shift_m}")


@dataclass
class PlayConfig:
    out: Path
    attempts: int = 30
    seed: int = 0
    # the defaults see for themselves (the scene estimated from the two views); the simulator's
    # privileged stand-ins are "symbolic" (planner) and "sim" (judge, detector)
    planner: str = "vision"  # see tether.play.registry.PLANNERS
    fallback_planner: str | None = "vision"  # plans when the planner fails (None: skip the attempt)
    evaluator: str = "vision"  # the judge; see tether.play.registry.JUDGES
    detector: str = "vision"  # the intervention detector; see tether.play.registry.DETECTORS
    correspondence: str = field(default_factory=default_matcher)  # dense with torch, else sift
    demos: Path | None = None  # a dataset with demos of every task (required for a world without an expert)
    demos_per_task: int = 10
    top_k: int = 3
    temperature: float = 10.0
    # successes join the demo library (off by default, as in the paper's Algorithm 1): each warp
    # adds its placement error to the next, so warping warped rollouts drifts (measured: release
    # offsets from the bowl's axis grew from 3.8 to 5.8 cm at the 90th percentile by generation 5)
    add_successes: bool = False
    # set objects down on the table at spots play spreads over the cell's zone for them (near the
    # warped demo's own spot, clear of the other objects vision sees; tether.play.spread), instead
    # of at each warped demo's own spot
    spread_dropoffs: bool = False
    spread: SpreadConfig = field(default_factory=SpreadConfig)
    save_infeasible_views: bool = True  # PNGs of the scene when no demo fits, under out/infeasible/
    library: Path | None = None
    planner_options: dict[str, Any] = field(default_factory=dict)
    evaluator_options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        if self.attempts < 0:
            raise ConfigError(f"attempts: must be >= 0, got {self.attempts}")
        if self.top_k < 1:
            raise ConfigError(f"top_k: must be >= 1, got {self.top_k}")
        if self.demos_per_task < 1:
            raise ConfigError(f"demos_per_task: must be >= 1, got {self.demos_per_task}")

    def to_json(self) -> dict[str, Any]:
        """The settings as they read back from ``play_config.json`` (tuples become lists)."""
        out: dict[str, Any] = {}
        for k, v in asdict(self).items():
            out[k] = str(Path(v).resolve()) if isinstance(v, Path) else v
        return json.loads(json.dumps(out, default=str))


def settings_diff(saved: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """``field: saved -> now`` for every setting (and world description) that differs."""
    keys = sorted((set(saved) | set(now)) - RESUMABLE)
    return [f"{k}: {saved.get(k)!r} -> {now.get(k)!r}" for k in keys if saved.get(k) != now.get(k)]


def check_or_save(config: PlayConfig, world: dict[str, Any], *, allow_changed: bool = False) -> list[str]:
    """Save the run's settings on first use; on resume, raise naming what changed (or, with
    ``allow_changed``, return the differences and save the new settings)."""
    path = config.out / CONFIG_NAME
    now = {**config.to_json(), "world": world}
    if path.exists():
        try:
            saved = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{path}: not valid JSON ({exc}); delete it to start the run's settings anew"
                              ) from exc
        # a setting added since the run started reads as its default (what that run did)
        saved = {**{k: v for k, v in defaults().to_json().items() if k in FIELDS}, **saved}
        diff = settings_diff(saved, now)
        if diff and not allow_changed:
            raise ConfigError(f"{config.out} was started with other settings; resuming would mix two runs. "
                              f"Changed: {'; '.join(diff)}. Use another --out, or --allow-changed to go "
                              "on anyway")
        if not diff:
            return []
    else:
        diff = []
    config.out.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(now, indent=2, default=str))
    tmp.replace(path)
    return diff


def defaults() -> PlayConfig:
    """The defaults (for the CLI): a config whose ``out`` is a placeholder."""
    return PlayConfig(out=Path("runs/play"))


FIELDS = tuple(f.name for f in fields(PlayConfig))
