"""Runs FrankaWorld against franky-sim inside a private network namespace and writes what happened
to a JSON file, for tests/test_robot_franka.py (and benchmarks/robot_kit.py) to judge.

    unshare -rn python tests/franky_scenarios.py WORKDIR OUT.json [SCENARIO ...]

WORKDIR holds cell.toml (cameras: two OpenCV file sources), calibration.json and demo.npz (the
actions of a demo recorded in tether's simulated world). One franky-sim session serves every
scenario, in order; a scenario that fails is recorded with its traceback and the next one runs.
The namespace has only a loopback interface, which this script brings up; it refuses to run where
any other interface exists. A stuck scenario dumps every thread's stack to stderr after 60 s.
"""

from __future__ import annotations

import faulthandler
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
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ALL = ("check_cli", "home", "refuse_workspace", "refuse_speed", "refuse_joint", "warped", "teleop",
       "stream_refusal", "fault")  # and "plans": every plan in WORKDIR/plans.npz (benchmarks/robot_kit.py)
START_OFFSET = (0.15, 0.1, -0.1, 0.1, 0.1, -0.1, 0.1)  # rad: franky-sim starts this far from home


def loopback_only() -> None:
    """Bring ``lo`` up; refuse to go on if this namespace has any other interface."""
    others = sorted({name for _i, name in socket.if_nameindex()} - {"lo"})
    if others:
        raise SystemExit(f"refusing to run outside a private network namespace (interfaces: {others})")
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    IFF_UP, IFF_LOOPBACK, IFF_RUNNING, SIOCSIFFLAGS = 0x1, 0x8, 0x40, 0x8914
    fcntl.ioctl(s.fileno(), SIOCSIFFLAGS, struct.pack("16sH", b"lo", IFF_UP | IFF_LOOPBACK | IFF_RUNNING))
    s.close()


def _die_with_parent() -> None:
    """In the child: get SIGTERM when this driver dies (a timeout kills it with SIGKILL, which
    would otherwise leave franky-sim running)."""
    import ctypes

    PR_SET_PDEATHSIG = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def start_sim(q0: list[float]) -> subprocess.Popen[str]:
    sim = subprocess.Popen(
        [sys.executable, str(HERE / "franky_cell.py"), ",".join(f"{v:.6f}" for v in q0)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=_die_with_parent,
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


def line_plan(start: np.ndarray, end_pos: np.ndarray, steps: int, quat_end: np.ndarray | None = None
              ) -> np.ndarray:
    from tether.rotations import slerp

    s = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, steps))
    pos = start[:3] + s[:, None] * (end_pos - start[:3])
    quat = slerp(start[3:7], start[3:7] if quat_end is None else quat_end, s)
    return np.c_[pos, quat, np.full(steps, start[7])]


def warped_plan(workdir: Path, shift: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
    """The demo's actions warped as if its objects had moved by ``shift`` (every waypoint)."""
    from tether.summary import toggle_waypoints
    from tether.warping import warp_trajectory

    demo = np.load(workdir / "demo.npz")
    actions = demo["actions"]
    wp = toggle_waypoints(actions)
    plan = warp_trajectory(actions, wp, actions[wp, :3] + shift).actions
    return plan, {"steps": len(plan), "waypoints": wp.tolist(), "shift": shift.tolist(),
                  "demo_steps": len(actions), "task": str(demo["task"]),
                  "instruction": str(demo["instruction"])}


def main(workdir: Path, out: Path, wanted: tuple[str, ...]) -> None:
    loopback_only()
    from tether.data import EpisodeDataset
    from tether.robot.config import load_cell_config
    from tether.robot.franka import make_franka_world
    from tether.rotations import quat_multiply, yaw_quat
    from tether.world import Recording

    cell = load_cell_config(workdir / "cell.toml")
    results: dict[str, Any] = {"scenarios": list(wanted)}
    t_session = time.monotonic()
    sim = start_sim(list(np.asarray(cell.robot.home) + START_OFFSET))
    results["sim_start_s"] = time.monotonic() - t_session
    world = None
    try:

        def run(name: str, fn: Callable[[], dict[str, Any]]) -> None:
            if name not in wanted:
                return
            t = time.monotonic()
            faulthandler.dump_traceback_later(60, exit=False)
            try:
                results[name] = {"ok": True, **fn()}
            except Exception:
                results[name] = {"ok": False, "error": traceback.format_exc()}
            finally:
                faulthandler.cancel_dump_traceback_later()
            results[name]["wall_s"] = time.monotonic() - t
            print(f"{name}: {'ok' if results[name]['ok'] else 'FAILED'} in {results[name]['wall_s']:.1f} s",
                  file=sys.stderr, flush=True)
            out.write_text(json.dumps(results, indent=2, default=float))

        def check_cli() -> dict[str, Any]:  # the real command, in this process (no new interpreter)
            from typer.testing import CliRunner

            from tether.cli import app

            r = CliRunner().invoke(app, ["robot", "check", "--config", str(workdir / "cell.toml"), "--json"])
            return {"rc": r.exit_code, "stdout": r.stdout, "output": r.output[-3000:]}

        run("check_cli", check_cli)
        world = make_franka_world(cell)
        sizes = {c: (cell.cameras[c].height, cell.cameras[c].width) for c in world.cameras}
        episodes = EpisodeDataset.create(workdir / "episodes", 15, sizes)

        def home() -> dict[str, Any]:
            q_before = world.joint_positions().tolist()
            o = world.go_home()
            return {"aborted": o.aborted, "reason": o.reason, "seconds": o.seconds,
                    "dq": float(np.abs(world.robot.current_joint_velocities).max()),
                    "q_before": q_before, "q": world.joint_positions().tolist(),
                    "home": list(cell.robot.home)}

        run("home", home)

        def refused(plan: np.ndarray) -> dict[str, Any]:
            q0 = world.joint_positions()
            sessions = world.controller_sessions
            o = world.execute(plan, record=Recording("t", "t"))
            time.sleep(0.2)
            return {"aborted": o.aborted, "steps": o.steps, "reason": o.reason,
                    "episode": o.episode is not None,
                    "moved_rad": float(np.abs(world.joint_positions() - q0).max()),
                    "in_control": bool(world.robot.is_in_control),
                    "sessions_started": world.controller_sessions - sessions}

        hold = world.robot_state().hold_action()
        run("refuse_workspace", lambda: refused(line_plan(hold, hold[:3] + [0.0, 0.0, -0.6], 60)))
        run("refuse_speed", lambda: refused(np.vstack([hold, hold + np.r_[0.1, 0, 0, 0, 0, 0, 0, 0]])))
        twist = quat_multiply(yaw_quat(np.radians(-175)), hold[3:7])
        run("refuse_joint", lambda: refused(line_plan(hold, hold[:3], 120, quat_end=twist)))

        plan, info = warped_plan(workdir, np.array([0.03, -0.04, 0.0]))
        results["plan"] = info

        def warped() -> dict[str, Any]:
            world.go_home()
            sessions = world.controller_sessions
            rec = Recording(info["task"], info["instruction"],
                            {"source": "warped demo", "shift": info["shift"]})
            o = world.execute(plan, record=rec)
            assert o.episode is not None, o.reason
            assert world.last_tracking is not None
            res = {"aborted": o.aborted, "reason": o.reason, "steps": o.steps, "seconds": o.seconds,
                   "tracking": world.last_tracking.summary(), "gripper_width": float(world.gripper.width),
                   "sessions_started": world.controller_sessions - sessions,
                   "episode_index": episodes.append(o.episode), "episode_len": len(o.episode)}
            return res

        run("warped", warped)

        def teleop() -> dict[str, Any]:
            from tether.robot.teleop import KeyboardInput, TeleopSession, parse_script, scripted_keys

            world.go_home()
            ds = EpisodeDataset.create(workdir / "teleop", 15, sizes)
            keys = parse_script("f x8\nspace\n- x4\nd x6\nr x6\nenter\n")
            sessions = world.controller_sessions
            start = world.robot_state().tcp_position.copy()
            t = time.monotonic()
            res = TeleopSession(world, KeyboardInput(scripted_keys(keys)), ds, "teleop", "move around",
                                realtime=True).run(1)
            wall = time.monotonic() - t
            ep = ds.read(res.kept[0])
            end = world.robot_state()
            return {"kept": res.kept, "successes": res.successes, "len": len(ep),
                    "sessions_started": world.controller_sessions - sessions, "wall_s": wall,
                    "meta": ep.metadata, "start": start.tolist(), "end": end.tcp_position.tolist(),
                    "last_target": ep.actions[-1].tolist(), "gripper_closed": end.gripper_closed,
                    "frames": {c: int(f.shape[0]) for c, f in ep.frames.items()}}

        run("teleop", teleop)

        def stream_refusal() -> dict[str, Any]:
            s = world.stream()
            a = world.robot_state().hold_action()
            first = s.send(a)
            far = a.copy()
            far[2] = cell.workspace.minimum[2] - 0.05  # below the table
            reason = s.send(far)
            again = s.send(a)
            o = s.close()
            time.sleep(0.2)
            return {"first": first, "reason": reason, "again": again, "aborted": o.aborted, "steps": o.steps,
                    "in_control": bool(world.robot.is_in_control)}

        run("stream_refusal", stream_refusal)

        def fault() -> dict[str, Any]:
            world.go_home()
            trip_at = 20

            def on_step(i: int) -> None:
                if i == trip_at:
                    os.kill(sim.pid, signal.SIGUSR1)

            before = len(EpisodeDataset.open(workdir / "episodes"))
            rec = Recording(info["task"], info["instruction"], {"source": "fault test"})
            o = world.execute(plan, record=rec, on_step=on_step)
            q1 = world.joint_positions()
            time.sleep(0.5)
            drift = float(np.abs(world.joint_positions() - q1).max())
            to_end = float(np.linalg.norm(world.robot_state().tcp_position - plan[-1, :3]))
            errors = bool(world.robot.has_errors)
            refused = world.execute(plan[:5])
            res: dict[str, Any] = {
                "aborted": o.aborted, "reason": o.reason, "steps": o.steps, "trip_at": trip_at,
                "drift_after_rad": drift, "tcp_to_plan_end_m": to_end, "has_errors": errors,
                "refused_while_faulted": {"aborted": refused.aborted, "steps": refused.steps,
                                          "reason": refused.reason},
            }
            assert o.episode is not None
            res["episode_index"] = episodes.append(o.episode)
            res["episode_len"] = len(o.episode)
            res["episode_meta_aborted"] = bool(o.episode.metadata.get("aborted"))
            back = EpisodeDataset.open(workdir / "episodes")
            ep = back.read(res["episode_index"])
            res["reread_len"] = len(ep)
            res["reread_frames"] = {c: int(f.shape[0]) for c, f in ep.frames.items()}
            res["dataset_len_before"], res["dataset_len"] = before, len(back)
            h = world.go_home()
            res["home_after"] = {"aborted": h.aborted, "has_errors": bool(world.robot.has_errors)}
            again = world.execute(plan[:10])
            res["after_recovery"] = {"aborted": again.aborted, "steps": again.steps}
            return res

        run("fault", fault)

        def plans() -> dict[str, Any]:
            out = {}
            with np.load(workdir / "plans.npz") as z:
                for name in z.files:
                    world.go_home()
                    o = world.execute(z[name])
                    track = world.last_tracking.summary() if o.steps and world.last_tracking else None
                    out[name] = {"aborted": o.aborted, "reason": o.reason, "steps": o.steps,
                                 "seconds": o.seconds, "tracking": track}
                    print(f"  {name}: {'aborted' if o.aborted else 'ok'} {o.steps} steps", file=sys.stderr,
                          flush=True)
            return {"plans": out}

        run("plans", plans)
    finally:
        if world is not None:
            world.close()
        results["session_s"] = time.monotonic() - t_session
        sim.send_signal(signal.SIGTERM)
        try:
            sim.wait(10)
        except subprocess.TimeoutExpired:
            sim.kill()
        out.write_text(json.dumps(results, indent=2, default=float))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), tuple(sys.argv[3:]) or ALL)
