"""The challenge tasks through the command line: snapshot, demos record, eval, run."""

import json

import pytest
from typer.testing import CliRunner

from tether.cli import app

runner = CliRunner()


def test_snapshot_lays_out_a_challenge_scene(tmp_path):
    r = runner.invoke(app, ["sim", "snapshot", "--out", str(tmp_path), "--task", "insert-pod", "--seed", "1"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "left.png").exists()
    calib = json.loads((tmp_path / "calibration.json").read_text())
    # the pod scene's cameras are the closer ones
    assert abs(calib["left"]["world_from_camera"][0][3] - 0.28) < 1e-6


@pytest.mark.slow  # a recorded demo (3 cameras rendered) and a warped rollout: a minute on 2 cores
def test_record_eval_run(tmp_path):
    ds = tmp_path / "pod"
    r = runner.invoke(app, ["demos", "record", "--task", "insert-pod", "--num", "1", "--out", str(ds),
                            "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout.strip().splitlines()[-1])["successes"] == 1
    r = runner.invoke(app, ["eval", "--task", "insert-pod", "--demos", str(ds), "--trials", "1",
                            "--correspondence", "oracle", "--json"])
    assert r.exit_code == 0, r.output
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["task"] == "insert-pod" and res["trials"] == 1
    out = tmp_path / "run"
    r = runner.invoke(app, ["run", "--task", "insert-pod", "--demos", str(ds), "--out", str(out),
                            "--correspondence", "oracle", "--trial", "2"])
    assert r.exit_code == 0, r.output
    assert json.loads((out / "report.json").read_text())["trial"] == 2
    assert (out / "rollout.png").exists()
