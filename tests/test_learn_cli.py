"""``tether learn train`` and ``tether learn eval`` with the issue's flags; the eval's last line is JSON."""

import json

from typer.testing import CliRunner

from learn_data import make_dataset
from tether.cli import app

TASK = "pineapple-table-bowl"


def test_train_then_eval_through_the_cli(tmp_path):
    data = make_dataset(tmp_path / "ds", episodes=2, extra=False, task=TASK)
    runner = CliRunner()
    out = tmp_path / "ckpt"
    r = runner.invoke(app, ["learn", "train", "--data", str(data), "--task", TASK, "--out", str(out),
                            "--steps", "2", "--encoder", "efficientnet-lite0", "--batch-size", "4", "--json"])
    assert r.exit_code == 0, r.output
    trained = json.loads(r.stdout.strip().splitlines()[-1])
    assert trained["steps"] == 2 and trained["episodes"] == 2 and (out / "model.safetensors").is_file()
    r = runner.invoke(app, ["learn", "eval", "--ckpt", str(out), "--task", TASK, "--trials", "1",
                            "--seed", "3", "--max-steps", "8", "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(summary) == {"task", "policy", "checkpoint", "trials", "successes", "success_rate",
                            "mean_step_ms"}
    assert summary["policy"] == "diffusion" and summary["trials"] == 1


def test_bad_selection_exits_with_a_named_error(tmp_path):
    data = make_dataset(tmp_path / "ds", episodes=1, extra=False)
    r = CliRunner().invoke(app, ["learn", "train", "--data", str(data), "--task", TASK, "--out",
                                 str(tmp_path / "ckpt")])
    assert r.exit_code == 2 and "no successful episodes of task 'pineapple-table-bowl'" in r.output


def test_train_takes_the_frozen_block(tmp_path):
    data = make_dataset(tmp_path / "ds", episodes=2, extra=False, task=TASK)
    out = tmp_path / "ckpt"
    r = CliRunner().invoke(app, ["learn", "train", "--data", str(data), "--task", TASK, "--out", str(out),
                                 "--steps", "1", "--batch-size", "4", "--block", "2", "--head", "flatten"])
    assert r.exit_code == 0, r.output
    assert json.loads((out / "config.json").read_text())["policy"]["encoder"]["block"] == 2
    r = CliRunner().invoke(app, ["learn", "train", "--data", str(data), "--task", TASK, "--out",
                                 str(tmp_path / "bad"), "--block", "16"])
    assert r.exit_code == 2 and "encoder.block must lie in 0..15" in r.output


def test_bad_inference_setting_exits_with_a_named_error(tmp_path):
    r = CliRunner().invoke(app, ["learn", "eval", "--ckpt", str(tmp_path), "--task", TASK, "--trials", "1",
                                 "--inference-steps", "0"])
    assert r.exit_code == 2 and "inference_steps must be >= 1" in r.output
