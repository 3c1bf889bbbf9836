"""Challenge scenes: each task's fixtures, sizes, joint settings and placement, from TOML.

``configs/challenge.toml`` has one section per task. A task's scene is the default play world
(table, shelf, cameras, robot) with the pineapple and bowl left on the shelf as clutter, the
task's fixtures on the table, and, where the section says so, cameras moved (the paper moves them
closer for the coffee pod). Errors name the field: ``insert-pod.pod.radius: must be > 0``.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from tether.config_fields import color, integer, interval, number, required, table, unknown, vector
from tether.errors import ConfigError
from tether.sim.challenge import CHALLENGE_TASK_NAMES
from tether.sim.config import CameraConfig, SceneConfig, _parse_camera, load_config, read_packaged_or_file

CHALLENGE_CONFIG = "challenge.toml"
Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Placement:
    """Where a body's base centre is drawn (uniform in x, y) and its yaw range (deg)."""

    x: tuple[float, float]
    y: tuple[float, float]
    yaw: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class CabinetConfig:
    """A cabinet whose door (hinged on its -y edge, opening towards the robot) has a T knob.

    The knob's stem (0.5 cm thick) is what the fingers close on; its cap stops them sliding off
    when pulling. The hinge's damping and dry friction make the door need a steady pull.
    """

    placement: Placement
    width: float = 0.22  # y
    depth: float = 0.16  # x
    height: float = 0.26
    wall: float = 0.012
    door_thickness: float = 0.015
    stem: Vec3 = (0.035, 0.005, 0.015)  # out of the door, thickness (y), height
    cap: Vec3 = (0.006, 0.03, 0.03)
    knob_below_top: float = 0.035  # the hand above a top-down grasp clears the door top
    knob_from_edge: float = 0.025
    hinge_damping: float = 1.5  # N m s / rad
    hinge_friction: float = 0.4  # N m (dry friction)
    max_angle: float = 110.0  # deg
    open_angle: float = 60.0  # deg: success threshold
    mass: float = 20.0
    door_mass: float = 0.8
    color: Vec3 = (0.55, 0.40, 0.28)
    door_color: Vec3 = (0.72, 0.58, 0.40)
    knob_color: Vec3 = (0.20, 0.20, 0.22)


@dataclass(frozen=True)
class TapeConfig:
    """A roll of tape standing in a two-rail holder, and a hook stand with a short arm.

    The hook's arm points at the robot (-x) from the top of a post in front of a wall plate,
    falling slightly towards a small upturned tip; the roll hangs when the arm passes through its
    hole.
    """

    holder: Placement
    hook: Placement
    outer_radius: float = 0.04
    inner_radius: float = 0.028
    width: float = 0.012
    mass: float = 0.04
    rail_radius: float = 0.006
    rail_spacing: float = 0.04
    arm_height: float = 0.20  # arm axis above the table
    arm_length: float = 0.032  # post axis to tip axis: the hook's depth
    arm_radius: float = 0.004
    post_radius: float = 0.006
    post_lip: float = 0.003  # the post stands this far above the arm's root: a stop for the roll
    # a board behind the post, as a hook on a wall has: seen behind the roll where it is let go
    plate: Vec3 = (0.008, 0.16, 0.09)  # thickness (x), width (y), height (z)
    plate_gap: float = 0.003  # between the post and the plate
    tip_radius: float = 0.0025
    tip_rise: float = 0.005  # above the arm's top
    arm_slope: float = 10.0  # deg the arm falls towards its tip: a roll on it does not slide off the root
    color: Vec3 = (0.85, 0.75, 0.35)
    hook_color: Vec3 = (0.75, 0.76, 0.78)
    holder_color: Vec3 = (0.25, 0.35, 0.55)


@dataclass(frozen=True)
class PodConfig:
    """A coffee pod (cylinder) and a machine whose compartment is a cylindrical cup on its top."""

    pod_placement: Placement
    machine: Placement
    radius: float = 0.02
    height: float = 0.045
    mass: float = 0.015
    clearance: float = 0.008  # compartment diameter minus pod diameter
    depth: float = 0.025  # compartment wall height
    wall: float = 0.006
    machine_size: Vec3 = (0.14, 0.14, 0.09)  # block under the compartment (x, y, z)
    compartment_x: float = -0.02  # compartment axis in the machine frame (towards the front)
    seat_tolerance: float = 0.005  # pod base at most this far above the compartment floor
    color: Vec3 = (0.80, 0.15, 0.15)
    machine_color: Vec3 = (0.22, 0.22, 0.25)


@dataclass(frozen=True)
class WipeConfig:
    """A whiteboard with marker marks and a soft sponge.

    A mark is erased once the sponge has pressed on the board over it (normal force above
    ``min_force``) for ``erase_seconds`` in all; the task succeeds when ``success_fraction`` of
    the marks are gone.
    """

    board: Placement
    sponge_placement: Placement
    board_size: Vec3 = (0.22, 0.30, 0.012)
    marks: int = 24
    strokes: int = 3
    mark_radius: float = 0.007
    mark_spacing: float = 0.011
    mark_area: tuple[float, float] = (0.10, 0.18)  # x, y extent of the marked area (board frame)
    sponge_size: Vec3 = (0.09, 0.05, 0.035)
    sponge_mass: float = 0.03
    sponge_solref: tuple[float, float] = (0.01, 1.0)  # soft contact: a sponge gives a few mm
    min_force: float = 1.0  # N
    erase_seconds: float = 0.2
    success_fraction: float = 0.75
    board_color: Vec3 = (0.95, 0.95, 0.93)
    mark_color: Vec3 = (0.10, 0.15, 0.60)
    sponge_color: Vec3 = (0.90, 0.80, 0.20)


@dataclass(frozen=True)
class ClutterConfig:
    """Where the play world's fruit and container stand while a challenge task runs (shelf)."""

    fruit: Placement
    container: Placement


TaskFixtures = CabinetConfig | TapeConfig | PodConfig | WipeConfig
_FIXTURES: dict[str, tuple[str, type]] = {
    "open-cabinet": ("cabinet", CabinetConfig),
    "hang-tape": ("tape", TapeConfig),
    "insert-pod": ("pod", PodConfig),
    "wipe-board": ("wipe", WipeConfig),
}


@dataclass(frozen=True)
class ChallengeConfig:
    """The challenge part of a scene config: which task, its fixtures and the clutter."""

    task: str
    fixtures: TaskFixtures
    clutter: ClutterConfig
    camera_overrides: tuple[str, ...] = field(default=())  # cameras this task moved


# --- parsing ---------------------------------------------------------------------------------------


def _convert(v: Any, hint: Any, path: str) -> Any:
    if hint is float:
        return number(v, path)
    if hint is int:
        return integer(v, path)
    if hint is Placement:
        return _fill(Placement, v, path)
    if typing.get_origin(hint) is tuple:
        return vector(v, len(typing.get_args(hint)), path)
    raise ConfigError(f"{path}: unsupported field type {hint}")  # pragma: no cover - a coding error


def _fill(cls: type, d: Any, path: str) -> Any:
    """Build dataclass ``cls`` from a TOML table: known fields only, typed, defaults kept."""
    d = table(d, path)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown(d, set(fields), path)
    kwargs = {}
    for name, f in fields.items():
        if name in d or (f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING):
            kwargs[name] = _convert(required(d, name, path), hints[name], f"{path}.{name}")
    obj = cls(**kwargs)
    _check(obj, path)
    return obj


_SIGNED = {"compartment_x"}  # fields that may be zero or negative


def _check(obj: Any, path: str) -> None:
    """Sizes positive, ranges ordered, colours in [0, 1], fractions in (0, 1]."""
    for f in dataclasses.fields(obj):
        v, p = getattr(obj, f.name), f"{path}.{f.name}"
        if isinstance(obj, Placement):  # drawn from: a range may be a single value (a fixed yaw)
            interval(v, p, allow_point=True)
        elif f.name.endswith("color"):
            color(v, p)
        elif isinstance(v, float | int) and f.name not in _SIGNED and v <= 0:
            raise ConfigError(f"{p}: must be > 0, got {v}")
        elif isinstance(v, tuple) and all(isinstance(x, float) for x in v):
            vector(v, len(v), p, positive=True)
    if isinstance(obj, WipeConfig) and obj.success_fraction > 1:
        raise ConfigError(f"{path}.success_fraction: must be at most 1, got {obj.success_fraction}")
    if isinstance(obj, TapeConfig) and obj.inner_radius >= obj.outer_radius:
        raise ConfigError(f"{path}.inner_radius: must be below outer_radius "
                          f"({obj.inner_radius} >= {obj.outer_radius})")
    if isinstance(obj, CabinetConfig) and obj.open_angle >= obj.max_angle:
        raise ConfigError(f"{path}.open_angle: must be below max_angle ({obj.open_angle} >= {obj.max_angle})")


def parse_challenge(data: dict[str, Any], task: str) -> tuple[ChallengeConfig, dict[str, dict[str, Any]]]:
    """The challenge part for ``task`` and its camera overrides (raw tables) from a parsed file."""
    if task not in _FIXTURES:
        raise ConfigError(f"unknown challenge task {task!r}; known: {', '.join(CHALLENGE_TASK_NAMES)}")
    extra = sorted(set(data) - {"clutter", *CHALLENGE_TASK_NAMES})
    if extra:
        allowed = ", ".join(("clutter", *CHALLENGE_TASK_NAMES))
        raise ConfigError(f"{extra[0]}: unknown section (allowed: {allowed})")
    clutter = _fill(ClutterConfig, data.get("clutter"), "clutter")
    sec = data.get(task)
    if not isinstance(sec, dict):
        raise ConfigError(f"{task}: missing section [{task}]")
    key, cls = _FIXTURES[task]
    unknown(sec, {key, "cameras"}, task)
    fixtures = _fill(cls, sec.get(key), f"{task}.{key}")
    cams = table(sec.get("cameras", {}), f"{task}.cameras")
    return ChallengeConfig(task, fixtures, clutter, tuple(sorted(cams))), cams


def challenge_scene(task: str, base: SceneConfig | None = None,
                    path: str | Path | None = None) -> SceneConfig:
    """The scene of a challenge task: ``base`` (the default play world) plus the task's part."""
    data, source = read_packaged_or_file(CHALLENGE_CONFIG, path, "challenge config")
    cfg = base or load_config()
    part, cams = parse_challenge(data, task)
    cameras: dict[str, CameraConfig] = dict(cfg.cameras)
    for name, override in cams.items():
        if name not in cameras:
            raise ConfigError(f"{task}.cameras.{name}: the base scene has no camera {name!r}")
        old = dataclasses.asdict(cameras[name])
        merged = {k: v for k, v in old.items() if k != "name" and v is not None}
        merged.update(table(override, f"{task}.cameras.{name}"))
        cameras[name] = _parse_camera(name, merged)
    return replace(cfg, challenge=part, cameras=cameras, source=f"{cfg.source}+{source}[{task}]")


def scene_for(task: str | None, base: SceneConfig | None = None) -> SceneConfig:
    """The world a task runs in: its challenge scene, or ``base`` (default: the play world)."""
    from tether.sim.challenge import is_challenge

    if is_challenge(task):
        assert task is not None
        if base is not None and base.challenge is not None:
            if base.challenge.task != task:
                raise ConfigError(f"the scene config is the {base.challenge.task} scene, not {task}'s")
            return base
        return challenge_scene(task, base)
    return base or load_config()
