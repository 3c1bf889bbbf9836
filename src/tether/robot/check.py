"""``tether robot check``: connect to everything a cell file names and say what was found.

Each part is tried on its own, so one missing camera does not hide what the arm reports; the
result lists every problem found, and is empty of problems only when the cell is ready to run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tether.robot.config import CellConfig


@dataclass
class CheckReport:
    found: dict[str, Any] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "problems": self.problems, **self.found}


def realsense_devices() -> list[dict[str, str]]:
    """Serials and names of the RealSense devices on USB (empty without the SDK)."""
    try:
        import pyrealsense2 as rs
    except ImportError:
        return []
    out = []
    for dev in rs.context().query_devices():
        out.append(
            {"serial": dev.get_info(rs.camera_info.serial_number), "name": dev.get_info(rs.camera_info.name)}
        )
    return out


def check_cell(cell: CellConfig, log: Callable[[str], None] | None = None) -> CheckReport:
    from tether.calibration.files import load_calibrations
    from tether.robot.cameras import CameraRig
    from tether.robot.franka import FrankaWorld

    rep = CheckReport()
    say = log or (lambda _m: None)

    try:
        world = FrankaWorld(cell)
        s = world.robot.state
        st = world.robot_state()
        robot: dict[str, Any] = {
            "ip": cell.robot.ip,
            "mode": str(s.robot_mode),
            "has_errors": bool(world.robot.has_errors),
            "joint_positions": np.round(st.joint_positions, 4).tolist(),
            "tcp_position": np.round(st.tcp_position, 4).tolist(),
            "tcp_quat_wxyz": np.round(st.tcp_quat, 4).tolist(),
        }
        if world.gripper is not None:
            robot["gripper"] = {
                "width": round(float(world.gripper.width), 4),
                "max_width": round(float(world.gripper.max_width), 4),
            }
        why = world._guard.problem(st.joint_positions, measured=True, what="current pose: ")
        if why:
            rep.problems.append(why)
        if robot["has_errors"]:
            rep.problems.append("the arm reports errors (clear them in Desk or with go_home)")
        rep.found["robot"] = robot
        say(f"robot {cell.robot.ip}: {robot['mode']}, TCP at {robot['tcp_position']}")
        world.close()
        del world
    except Exception as exc:
        rep.problems.append(f"robot {cell.robot.ip}: {exc}")
        say(f"robot {cell.robot.ip}: {exc}")

    devices = realsense_devices()
    rep.found["realsense_devices"] = devices
    calibs = {}
    if cell.calibration is None:
        rep.problems.append("no [calibration] file in the cell: run `tether calibrate` and name it")
    else:
        try:
            calibs = load_calibrations(cell.calibration)
            rep.found["calibration"] = {"file": str(cell.calibration), "cameras": sorted(calibs)}
        except Exception as exc:
            rep.problems.append(str(exc))
    cams: dict[str, Any] = {}
    for name, cfg in cell.cameras.items():
        try:
            rig = CameraRig.from_cell(cell, [name])
            try:
                cam = rig.camera(name)
                frame = cam.read()
                cams[name] = {
                    **cam.describe(),
                    "frame": list(frame.image.shape),
                    "timestamp": frame.timestamp,
                }
            finally:
                rig.close()
            if name not in calibs:
                rep.problems.append(f"camera {name!r} has no calibration in {cell.calibration}")
            elif (calibs[name].width, calibs[name].height) != (cfg.width, cfg.height):
                rep.problems.append(
                    f"camera {name!r}: calibrated at {calibs[name].width}x{calibs[name].height}, "
                    f"streams {cfg.width}x{cfg.height}"
                )
            say(f"camera {name}: {cams[name].get('serial') or cams[name].get('source')} ok")
        except Exception as exc:
            cams[name] = {"error": str(exc)}
            rep.problems.append(f"camera {name!r}: {exc}")
            say(f"camera {name}: {exc}")
    rep.found["cameras"] = cams
    if len(cams) >= 2 and all("error" not in c for c in cams.values()):
        try:
            rig = CameraRig.from_cell(cell)
            try:
                cap = rig.capture()
                rep.found["sync_skew_ms"] = round(cap.skew * 1000, 2)
            finally:
                rig.close()
        except Exception as exc:
            rep.problems.append(f"synchronised capture: {exc}")
    if cell.task_library is not None:
        from tether.tasks import TaskLibrary

        try:
            rep.found["tasks"] = TaskLibrary.from_toml(cell.task_library).names
        except Exception as exc:
            rep.problems.append(str(exc))
    return rep
