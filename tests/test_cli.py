"""The command line, end to end on small inputs (typer's runner, same process)."""

import json

import pytest
from typer.testing import CliRunner

from tether.cli import app

pytestmark = pytest.mark.slow  # simulated rollouts: minutes on 2 cores

runner = CliRunner()


def _text(r) -> str:
    """Output with rich's line wrapping undone."""
    return " ".join(r.output.split())


def _last_json(output: str) -> dict:
    return json.loads(output.strip().splitlines()[-1])


def test_snapshot_record_show_view_eval(tmp_path):
    snap = tmp_path / "snap"
    r = runner.invoke(app, ["sim", "snapshot", "--out", str(snap), "--seed", "2"])
    assert r.exit_code == 0, r.output
    for name in ("left.png", "right.png", "wrist.png", "calibration.json"):
        assert (snap / name).exists()
    calib = json.loads((snap / "calibration.json").read_text())
    assert calib["left"]["convention"] == "opencv" and len(calib["left"]["K"]) == 3

    ds = tmp_path / "ds"
    r = runner.invoke(app, ["demos", "record", "--task", "pineapple-table-bowl", "--num", "1",
                            "--seed", "0", "--out", str(ds), "--json"])
    assert r.exit_code == 0, r.output
    summary = _last_json(r.stdout)
    assert set(summary) == {"task", "attempts", "successes", "episodes"}
    assert summary["successes"] == 1 and summary["episodes"] == [0]

    r = runner.invoke(app, ["demos", "show", str(ds)])
    assert r.exit_code == 0 and "pineapple-table-bowl" in r.stdout

    sheet = tmp_path / "ep0.png"
    r = runner.invoke(app, ["demos", "view", str(ds), "--episode", "0", "--out", str(sheet)])
    assert r.exit_code == 0 and sheet.stat().st_size > 10_000
    r = runner.invoke(app, ["demos", "view", str(ds), "--episode", "5", "--out", str(sheet)])
    assert r.exit_code == 2 and "out of range" in _text(r)

    r = runner.invoke(app, ["eval", "--task", "pineapple-table-bowl", "--demos", str(ds), "--trials", "1",
                            "--policy", "pose-oracle", "--json"])
    assert r.exit_code == 0, r.output
    res = _last_json(r.stdout)
    assert set(res) == {"task", "policy", "correspondence", "num_demos", "variant", "trials",
                        "successes", "success_rate", "infeasible", "mean_decision_s"}
    assert res["trials"] == 1 and res["policy"] == "pose-oracle"


def test_clear_errors(tmp_path):
    r = runner.invoke(app, ["demos", "show", str(tmp_path / "missing")])
    assert r.exit_code == 2 and "error" in _text(r)
    r = runner.invoke(app, ["demos", "record", "--task", "juggle", "--num", "1",
                            "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "unknown task" in _text(r)
    bad = tmp_path / "bad.toml"
    bad.write_text("[sim\n")
    r = runner.invoke(app, ["sim", "snapshot", "--out", str(tmp_path / "s"), "--config", str(bad)])
    assert r.exit_code == 2 and "not valid TOML" in _text(r)
    r = runner.invoke(app, ["play", "report", str(tmp_path)])
    assert r.exit_code == 2 and "no committed play attempts" in _text(r)


@pytest.mark.parametrize("command", [["eval", "--task", "pineapple-table-bowl", "--demos", "x"],
                                     ["demos", "record", "--task", "pineapple-table-bowl", "--num", "1",
                                      "--out", "x"], ["quickstart"], ["play", "--out", "x"]])
def test_workers_must_be_at_least_one(command):
    r = runner.invoke(app, [*command, "--workers", "0"])
    assert r.exit_code == 2 and "--workers" in _text(r)
