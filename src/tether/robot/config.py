"""The cell file: one TOML that says which robot, cameras, calibration, workspace, home pose, speed
limits, task library and table layout make up a real robot cell.

A bad file raises :class:`~tether.errors.ConfigError` whose message starts with the dotted path of
the offending field (``robot.home: must be a list of 7 numbers``), as the scene config does.
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tether.config_fields import box as _box
from tether.config_fields import choice as _choice
from tether.config_fields import image_size as _image_size
from tether.config_fields import integer as _int
from tether.config_fields import interval as _interval
from tether.config_fields import number as _num
from tether.config_fields import read_toml
from tether.config_fields import required as _req
from tether.config_fields import table as _table
from tether.config_fields import unknown as _unknown
from tether.config_fields import vector as _vec
from tether.errors import ConfigError
from tether.perception.cell import CellLayout, Surface, Zone
from tether.tasks import ROLES
from tether.world import Workspace

CAMERA_DRIVERS = ("realsense", "opencv")
ROBOT_MODELS = ("fr3", "panda")
INTRINSICS_SOURCES = ("factory", "calibration")
ARM_MAX_SPEED = 1.7  # m/s: the Franka's Cartesian translation limit

# Joint limits (rad) from Franka's datasheets; the margin in the cell file is kept inside them.
JOINT_LIMITS: dict[str, tuple[tuple[float, float], ...]] = {
    "panda": (
        (-2.8973, 2.8973),
        (-1.7628, 1.7628),
        (-2.8973, 2.8973),
        (-3.0718, -0.0698),
        (-2.8973, 2.8973),
        (-0.0175, 3.7525),
        (-2.8973, 2.8973),
    ),
    "fr3": (
        (-2.7437, 2.7437),
        (-1.7837, 1.7837),
        (-2.9007, 2.9007),
        (-3.0421, -0.1518),
        (-2.8065, 2.8065),
        (0.5445, 4.5169),
        (-3.0159, 3.0159),
    ),
}


@dataclass(frozen=True)
class GripperConfig:
    open_width: float = 0.08  # m
    grasp_width: float = 0.0  # m: the width a grasp aims for (0: whatever is between the fingers)
    grasp_force: float = 20.0  # N
    speed: float = 0.1  # m/s
    epsilon_inner: float = 0.08  # m: a grasp succeeds anywhere in [width - inner, width + outer]
    epsilon_outer: float = 0.08


@dataclass(frozen=True)
class RobotConfig:
    ip: str
    model: str = "fr3"
    home: tuple[float, ...] = (0.0, -0.6, 0.0, -2.3, 0.0, 1.7, 0.785)  # joint positions, rad
    dynamics_factor: float = 0.3  # fraction of the arm's velocity/acceleration/jerk limits
    joint_margin: float = 0.1  # rad kept from every joint limit
    collision_torque: tuple[float, ...] = (20.0,) * 7  # Nm: the arm's reflex threshold per joint
    collision_force: tuple[float, ...] = (30.0,) * 6  # N, Nm: the TCP wrench reflex threshold
    realtime: bool = True  # False only for simulators and kernels without PREEMPT_RT
    gripper: GripperConfig | None = field(default_factory=GripperConfig)

    @property
    def joint_limits(self) -> np.ndarray:
        return np.asarray(JOINT_LIMITS[self.model], dtype=np.float64)


@dataclass(frozen=True)
class SpeedLimits:
    max_speed: float = 0.5  # m/s of the TCP between plan steps
    max_rotation_speed: float = 1.5  # rad/s
    max_start_distance: float = 0.05  # m from the current TCP to a plan's first action


@dataclass(frozen=True)
class CameraConfig:
    name: str
    driver: str
    width: int
    height: int
    fps: int = 30
    serial: str | None = None  # realsense: which device
    playback: Path | None = None  # realsense: a recording played instead of a device
    source: str | int | None = None  # opencv: device index, path or URL
    intrinsics: str = "factory"  # realsense: factory K, or the calibration file's K


@dataclass(frozen=True)
class CellConfig:
    robot: RobotConfig
    cameras: dict[str, CameraConfig]
    calibration: Path | None
    workspace: Workspace
    limits: SpeedLimits
    control_hz: int = 15
    task_library: Path | None = None
    sync_tolerance: float = 0.02  # s: frames of one observation must be this close in time
    layout: CellLayout | None = None  # surfaces and reach, for play's vision components
    source: str = "<dict>"


# --- parsing helpers ---------------------------------------------------------------------------


def _scalar_or_vec(v: Any, n: int, path: str) -> tuple[float, ...]:
    if isinstance(v, int | float) and not isinstance(v, bool):
        return (_num(v, path, positive=True),) * n
    return _vec(v, n, path, positive=True)


def _path(v: Any, base: Path, what: str) -> Path:
    if not isinstance(v, str) or not v:
        raise ConfigError(f"{what}: must be a file path, got {v!r}")
    p = Path(v).expanduser()
    return p if p.is_absolute() else base / p


def _parse_layout(d: dict[str, Any], workspace: Workspace) -> CellLayout:
    """The ``[layout]`` section: the surfaces things stand on (the table first, lowest first), the
    box on the table the tasks still reach, all inside the workspace, and optional play zones."""
    p = "layout"
    _unknown(d, {"surfaces", "reach_x", "reach_y", "container_floor", "zones"}, p)
    raw = _req(d, "surfaces", p)
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f"{p}.surfaces: must be a non-empty list of tables ([[layout.surfaces]]), "
                          f"the table first; got {raw!r}")
    lo, hi = workspace.minimum, workspace.maximum
    surfaces: list[Surface] = []
    for i, s in enumerate(raw):
        sp = f"{p}.surfaces[{i}]"
        s = _table(s, sp)
        _unknown(s, {"name", "z", "x", "y"}, sp)
        name = _req(s, "name", sp)
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{sp}.name: must be a location name such as 'table' or 'shelf', got {name!r}")
        if i == 0 and name != "table":
            raise ConfigError(f"{sp}.name: the first surface is the table and must be named 'table', "
                              f"got {name!r}")
        if any(o.name == name for o in surfaces):
            raise ConfigError(f"{sp}.name: two surfaces are named {name!r}")
        z = _num(_req(s, "z", sp), f"{sp}.z")
        if not lo[2] <= z <= hi[2]:
            raise ConfigError(f"{sp}.z: {z} m is outside the workspace's heights [{lo[2]}, {hi[2]}]")
        if surfaces and z < surfaces[-1].z:
            raise ConfigError(f"{sp}.z: surfaces are listed lowest first; {z} m is below "
                              f"{surfaces[-1].name!r} at {surfaces[-1].z} m")
        surfaces.append(Surface(name, z, _interval(_req(s, "x", sp), f"{sp}.x"),
                                _interval(_req(s, "y", sp), f"{sp}.y")))
    reach = []
    for axis, key in enumerate(("reach_x", "reach_y")):
        r = _interval(_req(d, key, p), f"{p}.{key}")
        if r[0] < lo[axis] or r[1] > hi[axis]:
            raise ConfigError(f"{p}.{key}: {list(r)} reaches beyond the workspace "
                              f"[{lo[axis]}, {hi[axis]}] (workspace.min/max[{axis}])")
        reach.append(r)
    floor = _num(d.get("container_floor", 0.01), f"{p}.container_floor", lo=0.0)
    return CellLayout(tuple(surfaces), reach[0], reach[1], container_floor=floor,
                      zones=_parse_zones(d.get("zones", []), surfaces, reach))


def _parse_zones(raw: Any, surfaces: list[Surface], reach: list[tuple[float, float]]) -> tuple[Zone, ...]:
    """``[[layout.zones]]``: where play may set a role's object down on a surface (its centre)."""
    p = "layout.zones"
    if not isinstance(raw, list):
        raise ConfigError(f"{p}: must be a list of tables ([[layout.zones]]), got {raw!r}")
    zones: list[Zone] = []
    for i, z in enumerate(raw):
        zp = f"{p}[{i}]"
        z = _table(z, zp)
        _unknown(z, {"surface", "role", "x", "y"}, zp)
        name, role = _req(z, "surface", zp), _req(z, "role", zp)
        surface = next((s for s in surfaces if s.name == name), None)
        if surface is None:
            raise ConfigError(f"{zp}.surface: no surface named {name!r} (have {[s.name for s in surfaces]})")
        if role not in ROLES:
            raise ConfigError(f"{zp}.role: must be one of {', '.join(ROLES)}, got {role!r}")
        if any((o.surface, o.role) == (name, role) for o in zones):
            raise ConfigError(f"{zp}: a second zone for the {role} on the {name}")
        x, y = _interval(_req(z, "x", zp), f"{zp}.x"), _interval(_req(z, "y", zp), f"{zp}.y")
        if not (surface.contains(np.array([x[0], y[0]])) and surface.contains(np.array([x[1], y[1]]))):
            raise ConfigError(f"{zp}: x {list(x)}, y {list(y)} reaches beyond the {name}'s extent "
                              f"x {list(surface.x)}, y {list(surface.y)}")
        if name == surfaces[0].name and not (reach[0][0] <= x[0] and x[1] <= reach[0][1]
                                             and reach[1][0] <= y[0] and y[1] <= reach[1][1]):
            raise ConfigError(f"{zp}: x {list(x)}, y {list(y)} reaches beyond the tasks' reach on the table "
                              f"(layout.reach_x {list(reach[0])}, reach_y {list(reach[1])})")
        zones.append(Zone(name, role, x, y))
    return tuple(zones)


def _parse_gripper(d: dict[str, Any]) -> GripperConfig:
    p = "gripper"
    _unknown(d, {"open_width", "grasp_width", "grasp_force", "speed", "epsilon_inner", "epsilon_outer"}, p)
    g = GripperConfig()
    vals = {
        k: _num(d.get(k, getattr(g, k)), f"{p}.{k}", lo=0.0)
        for k in ("open_width", "grasp_width", "grasp_force", "speed", "epsilon_inner", "epsilon_outer")
    }
    for k in ("open_width", "grasp_force", "speed"):
        if vals[k] <= 0:
            raise ConfigError(f"{p}.{k}: must be > 0, got {vals[k]}")
    if vals["open_width"] > 0.08 or vals["grasp_width"] >= vals["open_width"]:
        raise ConfigError(
            f"{p}: need grasp_width < open_width <= 0.08 m, got {vals['grasp_width']} and "
            f"{vals['open_width']}"
        )
    if vals["grasp_force"] > 70:
        raise ConfigError(
            f"{p}.grasp_force: the Franka Hand's continuous force is at most 70 N, got {vals['grasp_force']}"
        )
    return GripperConfig(**vals)


def _parse_robot(d: dict[str, Any], gripper: GripperConfig | None) -> RobotConfig:
    p = "robot"
    _unknown(
        d,
        {
            "ip",
            "model",
            "home",
            "dynamics_factor",
            "joint_margin",
            "collision_torque",
            "collision_force",
            "realtime",
        },
        p,
    )
    ip = _req(d, "ip", p)
    if not isinstance(ip, str) or not ip:
        raise ConfigError(f"{p}.ip: must be the robot's address as a string, got {ip!r}")
    try:
        ipaddress.ip_address(ip)
    except ValueError:
        if not all(part.isalnum() or "-" in part for part in ip.split(".")):
            raise ConfigError(f"{p}.ip: not an IP address or host name: {ip!r}") from None
    model = _choice(d.get("model", "fr3"), ROBOT_MODELS, f"{p}.model")
    defaults = RobotConfig(ip=ip)
    home = _vec(d.get("home", list(defaults.home)), 7, f"{p}.home")
    margin = _num(d.get("joint_margin", defaults.joint_margin), f"{p}.joint_margin", lo=0.0)
    limits = np.asarray(JOINT_LIMITS[model])
    for i, q in enumerate(home):
        lo, hi = limits[i]
        if not lo + margin <= q <= hi - margin:
            raise ConfigError(
                f"{p}.home[{i}]: {q} rad is not within joint {i + 1}'s limits "
                f"[{lo}, {hi}] less the {margin} rad margin ({model})"
            )
    factor = _num(d.get("dynamics_factor", defaults.dynamics_factor), f"{p}.dynamics_factor", positive=True)
    if factor > 1:
        raise ConfigError(f"{p}.dynamics_factor: must be in (0, 1], got {factor}")
    realtime = d.get("realtime", True)
    if not isinstance(realtime, bool):
        raise ConfigError(f"{p}.realtime: must be true or false, got {realtime!r}")
    return RobotConfig(
        ip=ip,
        model=model,
        home=home,
        dynamics_factor=factor,
        joint_margin=margin,
        collision_torque=_scalar_or_vec(d.get("collision_torque", 20.0), 7, f"{p}.collision_torque"),
        collision_force=_scalar_or_vec(d.get("collision_force", 30.0), 6, f"{p}.collision_force"),
        realtime=realtime,
        gripper=gripper,
    )


def _parse_camera(name: str, d: Any, base: Path) -> CameraConfig:
    p = f"cameras.{name}"
    d = _table(d, p)
    _unknown(d, {"driver", "serial", "playback", "source", "width", "height", "fps", "intrinsics"}, p)
    driver = _choice(_req(d, "driver", p), CAMERA_DRIVERS, f"{p}.driver")
    width, height = _image_size(d, p)
    serial = d.get("serial")
    if serial is not None and (not isinstance(serial, str) or not serial):
        raise ConfigError(f"{p}.serial: must be the device's serial number as a string, got {serial!r}")
    playback = _path(d["playback"], base, f"{p}.playback") if "playback" in d else None
    source = d.get("source")
    if driver == "realsense":
        if serial is None and playback is None:
            raise ConfigError(f"{p}: a realsense camera needs a serial (or a playback recording)")
        if source is not None:
            raise ConfigError(f"{p}.source: only for opencv cameras; realsense cameras are chosen by serial")
    else:
        if source is None:
            raise ConfigError(f"{p}.source: missing required field (an opencv device index, file or URL)")
        if isinstance(source, bool) or not isinstance(source, int | str):
            raise ConfigError(f"{p}.source: must be a device index or a path/URL, got {source!r}")
        if isinstance(source, str) and "://" not in source and not source.startswith("/dev/"):
            source = str(_path(source, base, f"{p}.source"))
        if serial is not None or playback is not None:
            raise ConfigError(f"{p}: serial and playback are for realsense cameras")
    intrinsics = _choice(
        d.get("intrinsics", "factory" if driver == "realsense" else "calibration"),
        INTRINSICS_SOURCES,
        f"{p}.intrinsics",
    )
    if driver == "opencv" and intrinsics == "factory":
        raise ConfigError(f"{p}.intrinsics: opencv cameras have no factory intrinsics; use 'calibration'")
    return CameraConfig(
        name=name,
        driver=driver,
        width=width,
        height=height,
        fps=_int(d.get("fps", 30), f"{p}.fps", lo=1),
        serial=serial,
        playback=playback,
        source=source,
        intrinsics=intrinsics,
    )


def parse_cell_config(data: dict[str, Any], source: str = "<dict>", base: Path | None = None) -> CellConfig:
    """Validate a parsed cell TOML; relative paths are resolved against ``base``."""
    base = base or Path.cwd()
    data = _table(data, "<root>")
    _unknown(
        data,
        {"robot", "gripper", "cameras", "calibration", "workspace", "limits", "control", "tasks", "layout"},
        "",
    )
    gripper = _parse_gripper(_table(data["gripper"], "gripper")) if "gripper" in data else GripperConfig()
    robot = _parse_robot(_table(_req(data, "robot", ""), "robot"), gripper)

    cams = _table(_req(data, "cameras", ""), "cameras")
    cameras = {name: _parse_camera(name, cd, base) for name, cd in cams.items()}
    if len(cameras) < 2:
        raise ConfigError(f"cameras: tether needs two calibrated static cameras, got {len(cameras)}")
    serials = [c.serial for c in cameras.values() if c.serial]
    if len(set(serials)) != len(serials):
        raise ConfigError(f"cameras: two cameras share a serial ({', '.join(serials)})")

    calibration = None
    if "calibration" in data:
        cal = _table(data["calibration"], "calibration")
        _unknown(cal, {"file"}, "calibration")
        calibration = _path(_req(cal, "file", "calibration"), base, "calibration.file")

    workspace = Workspace(*_box(_req(data, "workspace", ""), "workspace"))
    layout = _parse_layout(_table(data["layout"], "layout"), workspace) if "layout" in data else None

    lim = _table(data.get("limits", {}), "limits")
    _unknown(lim, {"max_speed", "max_rotation_speed", "max_start_distance"}, "limits")
    d = SpeedLimits()
    limits = SpeedLimits(
        max_speed=_num(lim.get("max_speed", d.max_speed), "limits.max_speed", positive=True),
        max_rotation_speed=_num(
            lim.get("max_rotation_speed", d.max_rotation_speed), "limits.max_rotation_speed", positive=True
        ),
        max_start_distance=_num(
            lim.get("max_start_distance", d.max_start_distance), "limits.max_start_distance", positive=True
        ),
    )
    reach = robot.dynamics_factor * ARM_MAX_SPEED
    if limits.max_speed > reach:
        raise ConfigError(
            f"limits.max_speed: {limits.max_speed} m/s is more than the arm can follow at "
            f"robot.dynamics_factor = {robot.dynamics_factor} ({reach:.2f} m/s of the arm's "
            f"{ARM_MAX_SPEED} m/s); lower the limit or raise the factor"
        )

    ctl = _table(data.get("control", {}), "control")
    _unknown(ctl, {"hz", "sync_tolerance"}, "control")
    hz = _int(ctl.get("hz", 15), "control.hz", lo=1)
    tol = _num(ctl.get("sync_tolerance", 0.02), "control.sync_tolerance", positive=True)

    library = None
    if "tasks" in data:
        t = _table(data["tasks"], "tasks")
        _unknown(t, {"library"}, "tasks")
        library = _path(_req(t, "library", "tasks"), base, "tasks.library")

    return CellConfig(
        robot=robot,
        cameras=cameras,
        calibration=calibration,
        workspace=workspace,
        limits=limits,
        control_hz=hz,  # type: ignore[arg-type]
        task_library=library,
        sync_tolerance=tol,
        layout=layout,
        source=source,
    )


def load_cell_config(path: str | Path) -> CellConfig:
    """Load and validate a cell file; paths inside it are relative to the file."""
    p = Path(path)
    return parse_cell_config(read_toml(p, "cell config"), source=str(p), base=p.resolve().parent)


EXAMPLE_CELL = """\
# A tether robot cell: a Franka arm, two static cameras, their calibration and the limits plans obey.
# Units: metres, radians, seconds. Positions are in the robot base frame.

[robot]
ip = "172.16.0.2"              # the arm's FCI address (Desk: Settings > Network)
model = "fr3"                  # fr3 or panda: which joint limits apply
home = [0.0, -0.6, 0.0, -2.3, 0.0, 1.7, 0.785]
dynamics_factor = 0.3          # fraction of the arm's velocity/acceleration/jerk limits
joint_margin = 0.1             # rad kept from every joint limit
collision_torque = 20.0        # Nm, reflex threshold (one value or seven)
collision_force = 30.0         # N, reflex threshold on the TCP wrench (one value or six)

[gripper]
open_width = 0.08
grasp_force = 20.0             # N
speed = 0.1                    # m/s

[cameras.left]
driver = "realsense"
serial = "000000000001"        # `tether robot check` lists the serials it finds
width = 640
height = 480
fps = 30

[cameras.right]
driver = "realsense"
serial = "000000000002"
width = 640
height = 480
fps = 30

[calibration]
file = "calibration.json"      # written by `tether calibrate extrinsics`

[workspace]
min = [0.2, -0.6, -0.02]
max = [1.0, 0.6, 0.8]

[limits]
max_speed = 0.5                # m/s
max_rotation_speed = 1.5       # rad/s
max_start_distance = 0.05      # m between the arm and a plan's first pose

# What play's vision components know of the cell (`tether play --world franka`): the surfaces
# objects stand on, lowest first (the first is the table: its top height z and extent x, y), and
# the part of the table the tasks still reach. Measure them in the robot base frame.
[layout]
reach_x = [0.3, 0.75]
reach_y = [-0.35, 0.35]
container_floor = 0.01         # m a fruit in the container rests above the container's base

[[layout.surfaces]]
name = "table"
z = 0.0
x = [0.2, 1.0]
y = [-0.6, 0.6]

# [[layout.zones]]             # optional: where play sets each role down (tether play --spread-dropoffs);
# surface = "table"            # without one, play spreads over the box of the demos' own drop-off spots
# role = "container"
# x = [0.35, 0.55]
# y = [-0.35, -0.2]

# [[layout.surfaces]]          # a shelf, if the task library uses one
# name = "shelf"
# z = 0.25
# x = [0.75, 0.95]
# y = [-0.3, 0.3]
"""
