"""Runs FrankaWorld against franky-sim inside a private network namespace and writes what happened
to a JSON file, for tests/test_robot_franka.py to judge.

    unshare -rn python tests/franky_scenarios.py WORKDIR OUT.json

WORKDIR holds cell.toml (cameras: two OpenCV file sources), calibration.json, a demo dataset
(demos/) and an empty folder for the recorded episodes (episodes/). The namespace has only a
loopback interface, which this script brings up; it refuses to run where any other exists.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import time
import traceback
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def loopback_only() -> None:
    """Bring ``lo`` up; refuse to go on if this namespace has any other interface."""
    others = sorted({name for _i, name in socket.if_nameindex()} - {"lo"})
    if others:
        raise SystemExit(f"refusing to run outside a private network namespace (interfaces: {others})")
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    IFF_UP, IFF_LOOPBACK, IFF_RUNNING, SIOCSIFFLAGS = 0x1, 0x8, 0x40, 0x8914
    fcntl.ioctl(s.fileno(), SIOCSIFFLAGS, struct.pack("16sH", b"lo", IFF_UP | IFF_LOOPBACK | IFF_RUNNING))
    s.close()


def start_sim() -> subprocess.Popen[str]:
    sim = subprocess.Popen(
        [sys.executable, str(HERE / "franky_cell.py")],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + 60
    assert sim.stdout is not None
    for line in sim.stdout:
        if line.startswith("ready"):
            return sim
        if time.monotonic() > deadline:
            break
    sim.kill()
    raise RuntimeError("franky-sim did not start")


def line_plan(
    start: np.ndarray, end_pos: np.ndarray, steps: int, quat_end: np.ndarray | None = None
) -> np.ndarray:
    from tether.rotations import slerp

    s = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, steps))
    pos = start[:3] + s[:, None] * (end_pos - start[:3])
    quat = slerp(start[3:7], start[3:7] if quat_end is None else quat_end, s)
    return np.c_[pos, quat, np.full(steps, start[7])]


def main(workdir: Path, out: Path) -> None:
    loopback_only()
    from tether.data import EpisodeDataset
    from tether.robot.config import load_cell_config
    from tether.robot.franka import make_franka_world
    from tether.rotations import quat_multiply, yaw_quat
    from tether.summary import toggle_waypoints
    from tether.warping import warp_trajectory
    from tether.world import Recording, WorldError

    results: dict[str, object] = {}
    sim = start_sim()
    t_session = time.monotonic()
    try:

        def run(name, fn) -> None:
            t = time.monotonic()
            try:
                results[name] = {"ok": True, **fn()}
            except Exception:
                results[name] = {"ok": False, "error": traceback.format_exc()}
            results[name]["wall_s"] = time.monotonic() - t  # type: ignore[index]
            print(
                f"{name}: {'ok' if results[name]['ok'] else 'FAILED'} in {time.monotonic() - t:.1f} s",  # type: ignore[index]
                file=sys.stderr,
                flush=True,
            )
            out.write_text(json.dumps(results, indent=2, default=float))

        def check_cli() -> dict:
            p = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "tether.cli",
                    "robot",
                    "check",
                    "--config",
                    str(workdir / "cell.toml"),
                    "--json",
                ],
                capture_output=True,
                text=True,
                timeout=60,
            )
            return {"rc": p.returncode, "stdout": p.stdout, "stderr": p.stderr[-3000:]}

        run("check_cli", check_cli)
        cell = load_cell_config(workdir / "cell.toml")
        world = make_franka_world(cell)
        ds = EpisodeDataset.create(workdir / "episodes", 15, {c: (120, 160) for c in world.cameras})

        def home() -> dict:
            o = world.go_home()
            return {
                "aborted": o.aborted,
                "dq": float(np.abs(world.robot.current_joint_velocities).max()),
                "q": world.joint_positions().tolist(),
                "home": list(cell.robot.home),
            }

        run("home", home)

        def refused(plan: np.ndarray) -> dict:
            q0 = world.joint_positions()
            try:
                world.execute(plan)
                return {"refused": False}
            except WorldError as exc:
                time.sleep(0.3)
                return {
                    "refused": True,
                    "message": str(exc),
                    "moved_rad": float(np.abs(world.joint_positions() - q0).max()),
                    "in_control": bool(world.robot.is_in_control),
                }

        hold = world.robot_state().hold_action()
        run("refuse_workspace", lambda: refused(line_plan(hold, hold[:3] + [0.0, 0.0, -0.6], 60)))
        jump = np.vstack([hold, hold + np.r_[0.1, 0, 0, 0, 0, 0, 0, 0]])
        run("refuse_speed", lambda: refused(jump))
        twist = quat_multiply(yaw_quat(np.radians(-175)), hold[3:7])
        run("refuse_joint", lambda: refused(line_plan(hold, hold[:3], 120, quat_end=twist)))

        demo = EpisodeDataset.open(workdir / "demos").read(0, load_frames=False)
        wp = toggle_waypoints(demo.actions)
        shift = np.array([0.03, -0.04, 0.0])
        plan = warp_trajectory(demo.actions, wp, demo.actions[wp, :3] + shift).actions
        results["plan"] = {
            "steps": len(plan),
            "waypoints": wp.tolist(),
            "shift": shift.tolist(),
            "demo_steps": len(demo),
        }

        def warped(record: bool, slow: int = 1) -> dict:
            from tether.rotations import slerp_path

            world.go_home()
            run_plan = plan
            if slow > 1:  # the same path at 1/slow of the demo's speed
                t, at = np.arange(len(plan)), np.linspace(0, len(plan) - 1, slow * (len(plan) - 1) + 1)
                pos = np.stack([np.interp(at, t, plan[:, k]) for k in range(3)], 1)
                run_plan = np.c_[pos, slerp_path(t, plan[:, 3:7], at), plan[np.round(at).astype(int), 7]]
            rec = (
                Recording(demo.task, demo.instruction, {"source": "warped demo", "shift": shift.tolist()})
                if record
                else None
            )
            o = world.execute(run_plan, record=rec)
            res = {
                "aborted": o.aborted,
                "reason": o.reason,
                "steps": o.steps,
                "seconds": o.seconds,
                "plan_steps": len(run_plan),
                "tracking": world.last_tracking.summary(),
                "gripper_width": float(world.gripper.width),
            }
            if o.episode is not None:
                res["episode_index"] = ds.append(o.episode)
                res["episode_len"] = len(o.episode)
            return res

        run("warped", lambda: warped(True))
        run("warped_half_speed", lambda: warped(False, slow=2))

        def fault() -> dict:
            world.go_home()
            trip_at = 25

            def on_step(i: int) -> None:
                if i == trip_at:
                    os.kill(sim.pid, signal.SIGUSR1)

            o = world.execute(
                plan, record=Recording(demo.task, demo.instruction, {"source": "fault test"}), on_step=on_step
            )
            q1 = world.joint_positions()
            time.sleep(0.5)
            drift = float(np.abs(world.joint_positions() - q1).max())
            to_end = float(np.linalg.norm(world.robot_state().tcp_position - plan[-1, :3]))
            errors = bool(world.robot.has_errors)
            try:
                world.execute(plan[:5])
                refused_while_faulted = False
            except WorldError:
                refused_while_faulted = True
            res = {
                "aborted": o.aborted,
                "reason": o.reason,
                "steps": o.steps,
                "trip_at": trip_at,
                "drift_after_rad": drift,
                "tcp_to_plan_end_m": to_end,
                "has_errors": errors,
                "refused_while_faulted": refused_while_faulted,
            }
            assert o.episode is not None
            res["episode_index"] = ds.append(o.episode)
            res["episode_len"] = len(o.episode)
            res["episode_meta_aborted"] = bool(o.episode.metadata.get("aborted"))
            back = EpisodeDataset.open(workdir / "episodes")
            ep = back.read(res["episode_index"])
            res["reread_len"] = len(ep)
            res["reread_frames"] = {c: int(f.shape[0]) for c, f in ep.frames.items()}
            res["dataset_len"] = len(back)
            h = world.go_home()
            res["home_after"] = {"aborted": h.aborted, "has_errors": bool(world.robot.has_errors)}
            again = world.execute(plan[:20])
            res["after_recovery"] = {"aborted": again.aborted, "steps": again.steps}
            return res

        run("fault", fault)
        world.close()
    finally:
        results["session_s"] = time.monotonic() - t_session
        sim.send_signal(signal.SIGTERM)
        try:
            sim.wait(10)
        except subprocess.TimeoutExpired:
            sim.kill()
        out.write_text(json.dumps(results, indent=2, default=float))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
