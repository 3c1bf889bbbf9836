"""FrankaWorld against franky-sim (MuJoCo), started by the test inside a private network namespace.

One franky-sim session runs every scenario (tests/franky_scenarios.py); each test judges one part
of what it recorded. The demo is a scripted demo recorded (and judged a success) in tether's
simulated world, warped by a known object displacement and streamed through franky to the
simulated FR3. The cameras are two OpenCV file sources (their pictures do not matter here).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
W, H = 64, 48


def cell_toml(calib: Path, videos: dict[str, Path], ws_min, ws_max) -> str:
    cams = "".join(
        f'\n[cameras.{c}]\ndriver = "opencv"\nsource = "{p}"\nwidth = {W}\nheight = {H}\nfps = 15\n'
        for c, p in videos.items()
    )
    return f"""
[robot]
ip = "127.0.0.1"
model = "fr3"
realtime = false
dynamics_factor = 0.5
collision_torque = 25.0
collision_force = 35.0
{cams}
[calibration]
file = "{calib}"

[workspace]
min = {list(ws_min)}
max = {list(ws_max)}

[limits]
max_speed = 0.8
"""


def make_cell(work: Path) -> Path:
    """A cell directory: cell.toml, calibration.json, two small videos and demo.npz (a successful
    scripted demo's actions, recorded in the simulated world without rendering)."""
    from tether.calibration.files import save_calibrations
    from tether.geometry import CameraCalibration
    from tether.sim.demos import attempt_seed
    from tether.sim.expert import ScriptedExpert
    from tether.sim.layout import sample_layout
    from tether.sim.world import SimWorld
    from tether.world import Recording

    task = "pineapple-table-bowl"
    with SimWorld(render=False, cameras=[]) as w:
        rng = attempt_seed(0, task, 0)  # the first demo `tether demos record --seed 0` records
        w.reset(sample_layout(w, rng, task))
        plan = ScriptedExpert(w, rng).plan(task)
        start = w.truth.snapshot()
        o = w.execute(plan, record=Recording(task, "put the pineapple in the bowl"))
        assert o.completed and w.truth.evaluate(task, start).success, "the scripted demo failed in sim"
        np.savez(work / "demo.npz", actions=o.episode.actions, task=task,
                 instruction=o.episode.instruction)
        ws_min, ws_max = w.config.workspace_min, w.config.workspace_max
        true = SimWorld(render=False).calibrations()
    videos, calibs = {}, {}
    for i, c in enumerate(("left", "right")):
        frames = np.zeros((8, H, W, 3), np.uint8)
        frames[..., i] = np.arange(8)[:, None, None] * 30
        videos[c] = work / f"{c}.mp4"
        iio.imwrite(videos[c], frames, fps=15, codec="libx264", macro_block_size=1)
        K = np.diag([W / true[c].width, H / true[c].height, 1.0]) @ true[c].K
        calibs[c] = CameraCalibration(c, K, true[c].world_from_camera, W, H)
    save_calibrations(work / "calibration.json", calibs)
    (work / "cell.toml").write_text(cell_toml(work / "calibration.json", videos, ws_min, ws_max))
    return work


def run_scenarios(work: Path, *names: str, timeout: float = 240) -> dict:
    if shutil.which("unshare") is None:
        pytest.fail("util-linux's unshare is needed to give franky-sim a private network namespace")
    out = work / "result.json"
    env = {**os.environ,
           "PYTHONPATH": os.pathsep.join([str(HERE.parent / "src"), os.environ.get("PYTHONPATH", "")])}
    p = subprocess.run(["unshare", "-rn", sys.executable, str(HERE / "franky_scenarios.py"), str(work),
                        str(out), *names], capture_output=True, text=True, timeout=timeout, env=env,
                       stdin=subprocess.DEVNULL, start_new_session=True)
    why = f"scenario driver failed (rc {p.returncode}):\n{p.stdout[-2000:]}\n{p.stderr[-4000:]}"
    assert out.is_file(), why
    r = json.loads(out.read_text())
    r["_work"], r["_stderr"] = str(work), p.stderr[-4000:]
    return r


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> dict:
    return run_scenarios(make_cell(tmp_path_factory.mktemp("franky")))


def _ok(r: dict, name: str) -> dict:
    assert name in r, f"scenario {name} did not run: {sorted(r)}\n{r['_stderr']}"
    assert r[name]["ok"], r[name].get("error")
    return r[name]


def test_robot_check_connects_to_the_arm_and_both_cameras(session):
    c = _ok(session, "check_cli")
    assert c["rc"] == 0, c["output"]
    rep = json.loads(c["stdout"].strip().splitlines()[-1])
    assert rep["ok"] and rep["problems"] == []
    assert rep["robot"]["has_errors"] is False and len(rep["robot"]["joint_positions"]) == 7
    assert rep["robot"]["gripper"]["max_width"] == pytest.approx(0.08, abs=1e-3)
    assert set(rep["cameras"]) == {"left", "right"} and rep["cameras"]["left"]["frame"] == [H, W, 3]
    assert rep["calibration"]["cameras"] == ["left", "right"]


def test_go_home_reaches_the_home_joints(session):
    h = _ok(session, "home")
    assert not h["aborted"], h["reason"]
    assert np.abs(np.subtract(h["q_before"], h["home"])).max() > 0.1  # it had somewhere to go
    np.testing.assert_allclose(h["q"], h["home"], atol=2e-3)


@pytest.mark.parametrize(
    ("name", "words"),
    [("refuse_workspace", "outside the workspace"), ("refuse_speed", "m/s"), ("refuse_joint", "joint 7")],
)
def test_unsafe_plans_are_refused_before_any_motion(session, name, words):
    r = _ok(session, name)
    assert r["aborted"] and r["steps"] == 0 and not r["episode"], f"{name}: the plan ran"
    assert "refused before any motion" in r["reason"] and words in r["reason"]
    assert r["moved_rad"] < 1e-3 and not r["in_control"] and r["sessions_started"] == 0


def test_warped_demo_runs_end_to_end_and_tracks_the_plan(session):
    from tether.data import EpisodeDataset

    r = _ok(session, "warped")
    plan = session["plan"]
    assert not r["aborted"], r["reason"]
    assert r["steps"] == plan["steps"] and r["episode_len"] == plan["steps"] + 1
    assert r["sessions_started"] == 1  # the whole plan through one controller
    t = r["tracking"]
    print(f"\ntracking at demo speed: {json.dumps(t)}")
    assert t["ticks"] == plan["steps"] and t["late_ticks"] < plan["steps"] // 4
    assert t["mean_mm"] < 15.0 and t["max_mm"] < 80.0 and t["final_mm"] < 5.0 and t["max_deg"] < 15.0
    assert r["gripper_width"] > 0.07  # the demo ends with the gripper open again
    ep = EpisodeDataset.open(Path(session["_work"]) / "episodes").read(r["episode_index"])
    assert ep.metadata["tracking"]["ticks"] == plan["steps"] and not ep.metadata["aborted"]
    assert set(ep.calibration) == {"left", "right"} and ep.frames["left"].shape[1:] == (H, W, 3)
    closed = ep.actions[:, 7] >= 0.5
    assert closed.any() and not closed[-1]  # the grasp happened and was released


def test_teleop_streams_through_one_controller_session(session):
    r = _ok(session, "teleop")
    n = 8 + 1 + 4 + 6 + 6  # ticks of the key script before Enter
    assert r["kept"] == [0] and r["successes"] == 1 and r["len"] == n + 1
    assert r["sessions_started"] == 1  # not one controller restart per tick
    assert r["meta"]["stream"]["steps"] == n and not r["meta"]["aborted"]
    assert set(r["frames"].values()) == {n + 1}
    t = r["meta"]["tracking"]
    print(f"\nteleop tracking: {json.dumps(t)}, {r['wall_s']:.2f} s for {n} ticks")
    assert t["ticks"] == n and t["mean_mm"] < 15.0
    moved = np.subtract(r["end"], r["start"])
    # 8 ticks down, 6 along -y, 6 up, at 0.15 m/s for 1/15 s each: 1 cm a tick
    assert abs(moved[1] + 0.06) < 0.015 and abs(moved[2] + 0.02) < 0.015 and abs(moved[0]) < 0.01
    assert np.linalg.norm(np.subtract(r["end"], r["last_target"][:3])) < 0.03
    assert r["gripper_closed"]


def test_a_streamed_target_outside_the_workspace_halts_the_stream(session):
    r = _ok(session, "stream_refusal")
    assert r["first"] is None and "target refused" in r["reason"] and "outside the workspace" in r["reason"]
    assert r["again"] == r["reason"] and r["aborted"] and r["steps"] == 1 and not r["in_control"]


def test_a_reflex_mid_plan_stops_the_arm_and_leaves_the_dataset_consistent(session):
    f = _ok(session, "fault")
    assert f["aborted"] and "reflex" in f["reason"].lower(), f["reason"]
    assert f["trip_at"] < f["steps"] <= f["trip_at"] + 3  # stopped within a few ticks of the reflex
    assert f["drift_after_rad"] < 0.03  # braked where it was (franky-sim coasts a little)
    assert f["tcp_to_plan_end_m"] > 0.1  # and did not go on with the plan
    assert f["has_errors"]
    refused = f["refused_while_faulted"]
    assert refused["aborted"] and refused["steps"] == 0 and "earlier fault" in refused["reason"]
    assert f["episode_meta_aborted"] and f["episode_len"] == f["steps"] + 1
    assert f["reread_len"] == f["episode_len"] and set(f["reread_frames"].values()) == {f["episode_len"]}
    assert f["dataset_len"] == f["dataset_len_before"] + 1  # the aborted episode, whole; nothing half-written
    assert not f["home_after"]["aborted"] and not f["home_after"]["has_errors"]
    assert not f["after_recovery"]["aborted"]
    walls = {k: v["wall_s"] for k, v in session.items() if isinstance(v, dict) and "wall_s" in v}
    print(f"\nfranky-sim session: {session['session_s']:.1f} s (sim start {session['sim_start_s']:.1f} s); "
          + ", ".join(f"{k} {s:.1f} s" for k, s in walls.items()))
