"""FrankaWorld against franky-sim (MuJoCo), started by the test inside a private network namespace.

One franky-sim session runs every scenario (tests/franky_scenarios.py); each test judges one part
of what it recorded. The demo is recorded in tether's simulated world, warped by a known object
displacement and streamed through franky to the simulated FR3; the cameras are two OpenCV file
sources playing the demo's own frames.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

HERE = Path(__file__).resolve().parent


def _cell_toml(calib: Path, videos: dict[str, Path], ws_min, ws_max) -> str:
    cams = "".join(
        f'\n[cameras.{c}]\ndriver = "opencv"\nsource = "{p}"\nwidth = 160\nheight = 120\nfps = 15\n'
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


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> dict:
    if shutil.which("unshare") is None:
        pytest.fail("util-linux's unshare is needed to give franky-sim a private network namespace")
    from tether.robot.calibfile import save_calibrations
    from tether.sim.config import load_config
    from tether.sim.demos import record_demos
    from tether.sim.world import SimWorld

    work = tmp_path_factory.mktemp("franky")
    base = load_config()
    cams = {c: replace(base.cameras[c], width=160, height=120) for c in ("left", "right")}
    cfg = replace(base, cameras=cams)
    res = record_demos("pineapple-table-bowl", 1, 0, work / "demos", config=cfg)
    assert res.successes == 1
    from tether.data import EpisodeDataset

    ep = EpisodeDataset.open(work / "demos").read(0)
    videos = {}
    for c, frames in ep.frames.items():
        videos[c] = work / f"{c}.mp4"
        iio.imwrite(videos[c], frames, fps=15, codec="libx264", macro_block_size=1)
    with SimWorld(cfg, render=False) as w:
        save_calibrations(work / "calibration.json", w.calibrations())
    (work / "cell.toml").write_text(
        _cell_toml(work / "calibration.json", videos, cfg.workspace_min, cfg.workspace_max)
    )
    out = work / "result.json"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(HERE.parent / "src"), os.environ.get("PYTHONPATH", "")]),
    }
    p = subprocess.run(
        ["unshare", "-rn", sys.executable, str(HERE / "franky_scenarios.py"), str(work), str(out)],
        capture_output=True,
        text=True,
        timeout=240,
        env=env,
    )
    assert out.is_file(), (
        f"scenario driver failed (rc {p.returncode}):\n{p.stdout[-2000:]}\n{p.stderr[-4000:]}"
    )
    r = json.loads(out.read_text())
    r["_work"] = str(work)
    return r


def _ok(r: dict, name: str) -> dict:
    assert name in r, f"scenario {name} did not run: {sorted(r)}"
    assert r[name]["ok"], r[name].get("error")
    return r[name]


def test_robot_check_connects_to_the_arm_and_both_cameras(session):
    c = _ok(session, "check_cli")
    assert c["rc"] == 0, c["stderr"]
    rep = json.loads(c["stdout"].strip().splitlines()[-1])
    assert rep["ok"] and rep["problems"] == []
    assert rep["robot"]["has_errors"] is False and len(rep["robot"]["joint_positions"]) == 7
    assert rep["robot"]["gripper"]["max_width"] == pytest.approx(0.08, abs=1e-3)
    assert set(rep["cameras"]) == {"left", "right"}
    assert rep["cameras"]["left"]["frame"] == [120, 160, 3]
    assert rep["calibration"]["cameras"] == ["left", "right"]


def test_go_home_reaches_the_home_joints(session):
    h = _ok(session, "home")
    assert not h["aborted"]
    np.testing.assert_allclose(h["q"], h["home"], atol=2e-3)


@pytest.mark.parametrize(
    ("name", "words"),
    [("refuse_workspace", "outside the workspace"), ("refuse_speed", "m/s"), ("refuse_joint", "joint 7")],
)
def test_unsafe_plans_are_refused_before_any_motion(session, name, words):
    r = _ok(session, name)
    assert r["refused"], f"{name}: the plan was executed"
    assert words in r["message"]
    assert r["moved_rad"] < 1e-3 and not r["in_control"]


def test_warped_demo_runs_end_to_end_and_tracks_the_plan(session):
    r = _ok(session, "warped")
    plan = session["plan"]
    assert not r["aborted"], r["reason"]
    assert r["steps"] == plan["steps"] and r["episode_len"] == plan["steps"] + 1
    t = r["tracking"]
    print(f"\ntracking at demo speed: {json.dumps(t)}")
    assert t["ticks"] == plan["steps"] and t["late_ticks"] < plan["steps"] // 4
    assert t["mean_mm"] < 15.0 and t["max_mm"] < 80.0 and t["final_mm"] < 5.0 and t["max_deg"] < 15.0
    assert r["gripper_width"] > 0.07  # the demo ends with the gripper open again
    from tether.data import EpisodeDataset

    ds = EpisodeDataset.open(Path(session["_work"]) / "episodes")
    ep = ds.read(r["episode_index"])
    assert ep.metadata["tracking"]["ticks"] == plan["steps"] and not ep.metadata["aborted"]
    assert set(ep.calibration) == {"left", "right"} and ep.frames["left"].shape[1:] == (120, 160, 3)
    closed = ep.actions[:, 7] >= 0.5
    assert closed.any() and not closed[-1]  # the grasp happened and was released


def test_tracking_tightens_at_half_the_demo_speed(session):
    r = _ok(session, "warped_half_speed")
    assert not r["aborted"], r["reason"]
    t, full = r["tracking"], session["warped"]["tracking"]
    print(f"\nimpedance tracking at half speed: {json.dumps(t)}")
    assert t["ticks"] == r["plan_steps"] and t["final_mm"] < 5.0
    assert t["mean_mm"] < full["mean_mm"]


def test_a_reflex_mid_plan_stops_the_arm_and_leaves_the_dataset_consistent(session):
    f = _ok(session, "fault")
    assert f["aborted"] and "reflex" in f["reason"].lower(), f["reason"]
    assert f["trip_at"] < f["steps"] <= f["trip_at"] + 3  # stopped within a few ticks of the reflex
    assert f["drift_after_rad"] < 0.03  # braked where it was (franky-sim coasts a little)
    assert f["tcp_to_plan_end_m"] > 0.1  # and did not go on with the plan
    assert f["has_errors"] and f["refused_while_faulted"]
    assert f["episode_meta_aborted"] and f["episode_len"] == f["steps"] + 1
    assert f["reread_len"] == f["episode_len"] and set(f["reread_frames"].values()) == {f["episode_len"]}
    assert f["dataset_len"] == 2  # the warped demo and the aborted one, nothing half-written
    assert not f["home_after"]["aborted"] and not f["home_after"]["has_errors"]
    assert not f["after_recovery"]["aborted"]
    assert session["session_s"] < 150
