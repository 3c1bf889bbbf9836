"""The robot kit's commands end to end in the simulated world (typer's runner, same process).

``tether calibrate`` on boards the simulator renders and moves, judged against the simulator's
true cameras read here from a fresh world (not the command's own report); ``tether demos
teleop`` driven by a key script through the real SimWorld into a LeRobot v3 dataset.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from tether.calibration.files import load_calibrations, load_lenses
from tether.calibration.solve import pose_error
from tether.cli import app

runner = CliRunner()


def _last_json(output: str) -> dict:
    return json.loads(output.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def truth():
    from tether.sim.world import SimWorld

    with SimWorld(render=False) as w:
        return w.calibrations()


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """intrinsics, then extrinsics from the board on the table (file A); the same intrinsics, then
    hand-eye with the board in the gripper (file B)."""
    d = tmp_path_factory.mktemp("calib")
    a, b = d / "known.json", d / "handeye.json"
    r = runner.invoke(app, ["calibrate", "intrinsics", "--out", str(a), "--json"])
    assert r.exit_code == 0, r.output
    steps = {"intrinsics": _last_json(r.stdout)}
    b.write_text(a.read_text())
    (d / "lens.json").write_text(a.read_text())
    r = runner.invoke(app, ["calibrate", "extrinsics", "--out", str(a), "--json"])
    assert r.exit_code == 0, r.output
    steps["known-board"] = _last_json(r.stdout)
    r = runner.invoke(app, ["calibrate", "hand-eye", "--out", str(b), "--json"])
    assert r.exit_code == 0, r.output
    steps["hand-eye"] = _last_json(r.stdout)
    return a, b, steps


def test_intrinsics_focal_length_within_half_a_percent(calibrated, truth):
    a, _, steps = calibrated
    lenses = load_lenses(a)
    for cam in ("left", "right"):
        K, true_K = lenses[cam].K, truth[cam].K
        focal = np.abs(np.diag(K)[:2] / np.diag(true_K)[:2] - 1).max()
        print(f"\n{cam}: focal error {100 * focal:.3f} %, principal point off by "
              f"{np.abs(K[:2, 2] - true_K[:2, 2]).max():.2f} px, "
              f"reprojection RMS {steps['intrinsics']['cameras'][cam]['rms_px']:.3f} px")
        assert focal < 0.005
        assert np.abs(K[:2, 2] - true_K[:2, 2]).max() < 3.0
        assert steps["intrinsics"]["cameras"][cam]["rms_px"] < 0.5
        assert (lenses[cam].width, lenses[cam].height) == (640, 480)
    assert load_calibrations(a.parent / "lens.json") == {}  # a lens alone is no calibration for a world


@pytest.mark.parametrize("step", ["known-board", "hand-eye"])
def test_extrinsics_within_3_mm_and_0_3_degrees(calibrated, truth, step):
    a, b, steps = calibrated
    path = a if step == "known-board" else b
    calibs = load_calibrations(path)
    assert set(calibs) == {"left", "right"}
    for cam, c in calibs.items():
        dt, dr = pose_error(c.world_from_camera, truth[cam].world_from_camera)
        rms = steps[step]["cameras"][cam]["rms_px"]
        print(f"\n{cam} ({step}): {1000 * dt:.2f} mm, {dr:.3f} deg, reprojection RMS {rms:.3f} px")
        assert dt < 0.003 and dr < 0.3
        assert rms < 1.0
        np.testing.assert_allclose(c.K, load_lenses(path)[cam].K)
        assert (c.width, c.height) == (640, 480)
    log = json.loads(path.read_text())["_steps"]
    assert [s["step"] for s in log] == ["intrinsics", step]
    for pic in steps[step]["pictures"]:  # the corners and their reprojections, per camera
        from imageio.v3 import imread

        assert imread(pic).shape[1] >= 1280


def test_calibrate_refuses_what_it_cannot_do(tmp_path):
    r = runner.invoke(app, ["calibrate", "extrinsics", "--out", str(tmp_path / "none.json")])
    assert r.exit_code == 2 and "no intrinsics yet" in " ".join(r.output.split())
    r = runner.invoke(app, ["calibrate", "intrinsics", "--world", "franka"])
    assert r.exit_code == 2 and "needs --config" in " ".join(r.output.split())
    r = runner.invoke(app, ["calibrate", "extrinsics", "--out", str(tmp_path / "x.json"),
                            "--board-pose", "0.3,0.1"])
    assert r.exit_code == 2 and "x,y,z,roll,pitch,yaw" in " ".join(r.output.split())



def test_every_calibrate_command_takes_the_same_board_options():
    from typer.main import get_command

    group = get_command(app).commands["calibrate"]
    for name in ("board", "intrinsics", "extrinsics", "hand-eye"):
        opts = {p.name: (p.opts, p.default) for p in group.commands[name].params}
        assert opts["squares"] == (["--squares"], "6x4") and opts["square"] == (["--square"], 0.07)
        assert opts["marker"] == (["--marker"], 0.052)
        assert opts["dictionary"] == (["--dictionary"], "DICT_4X4_50")
        assert "spec" not in opts


@pytest.mark.parametrize("command", ["intrinsics", "extrinsics", "hand-eye"])
def test_a_bad_board_is_refused_before_a_world_starts(command):
    r = runner.invoke(app, ["calibrate", command, "--squares", "6by4"])
    assert r.exit_code == 2
    assert "--squares must be COLUMNSxROWS such as 6x4, got '6by4'" in " ".join(r.output.split())


def test_board_options_reach_the_printed_board(tmp_path):
    from imageio.v3 import imread

    out = tmp_path / "board.png"
    r = runner.invoke(app, ["calibrate", "board", "--out", str(out), "--squares", "5x3", "--square", "0.05",
                            "--marker", "0.04", "--dictionary", "DICT_5X5_100"])
    assert r.exit_code == 0, r.output
    assert "print it at 25.0 x 15.0 cm" in " ".join(r.output.split())
    h, w = imread(out).shape[:2]
    assert abs(w / h - 5 / 3) < 0.01

SCRIPT = """
# episode 1: down, grasp, up, marked a success
f x10
space
- x6
r x6
enter
# episode 2: discarded
w x4
z
# episode 3: a short failure
a x3
x
"""


def test_teleop_in_sim_from_a_key_script(tmp_path):
    from tether.data import EpisodeDataset

    script = tmp_path / "keys.txt"
    script.write_text(SCRIPT)
    out = tmp_path / "teleop"
    r = runner.invoke(app, ["demos", "teleop", "--out", str(out), "--task", "pineapple-table-bowl",
                            "--num", "3", "--script", str(script), "--camera", "left", "--camera", "right",
                            "--json"])
    assert r.exit_code == 0, r.output
    res = _last_json(r.stdout)
    assert res["kept"] == [0, 1] and res["discarded"] == 1 and res["successes"] == 1 and not res["quit"]
    ds = EpisodeDataset.open(out)
    assert ds.cameras == {"left": (480, 640), "right": (480, 640)} and ds.fps == 15
    ep = ds.read(0)
    assert len(ep) == 10 + 1 + 6 + 6 + 1 and ep.success
    meta = ep.metadata
    assert meta["source"] == "teleop" and meta["success_by"] == "operator" and meta["world"] == "sim"
    assert meta["sim_success"] is False  # the operator's mark and the simulator's own verdict, apart
    assert set(meta["initial_objects"]) == set(meta["final_objects"]) and not meta["aborted"]
    assert ep.actions[10, 7] == 1.0 and ep.actions[9, 7] == 0.0  # the gripper closed at the space
    z = ep.state[:, 10]
    assert z[10] < z[0] - 0.07 and z[-1] > z[17] + 0.03  # down 10 ticks at 0.15 m/s, then up
    assert set(ep.calibration) == {"left", "right"}
    second = ds.read(1)
    assert not second.success and len(second) == 4
    assert second.metadata["initial_objects"] != meta["initial_objects"]  # the scene was reset between
