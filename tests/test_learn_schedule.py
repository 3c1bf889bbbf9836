"""Retraining every N play attempts: which tasks start when, the commands, the curve read back."""

import json

import pytest

from tether.learn.schedule import RESULT, BackgroundTrainer, TrainEvery, curve


class Recorder(BackgroundTrainer):
    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.started = []

    def start(self, task, folder):
        folder.mkdir(parents=True, exist_ok=True)
        self.started.append((task, folder.name))


def test_every_n_attempts_each_task_with_enough_successes(tmp_path):
    t = Recorder(tmp_path, tmp_path / "play", TrainEvery(every=10, min_successes=3))
    t.on_attempt(7, {"a": 5})
    assert t.started == []
    t.on_attempt(10, {"a": 5, "b": 2})
    assert t.started == [("a", "attempt-000010")]
    t.on_attempt(10, {"a": 5})  # once per attempt count
    t.on_attempt(20, {"a": 9, "b": 3})
    assert t.started[1:] == [("a", "attempt-000020"), ("b", "attempt-000020")]
    # cut off before its result: started again on resume; finished ones are left alone
    (tmp_path / "learn" / "a" / "attempt-000010" / RESULT).write_text("{}")
    assert [f.name for f in t.resume()] == ["attempt-000020", "attempt-000020"]


def test_the_command_trains_then_evaluates_and_keeps_the_last_json_line(tmp_path):
    t = BackgroundTrainer(tmp_path, tmp_path / "play", TrainEvery(every=5, steps=300, trials=4, seed=2),
                          python="py")
    cmd = t.command("pineapple-table-bowl", t.folder("pineapple-table-bowl", 5))
    assert "learn train --data" in cmd and "--steps 300" in cmd and " && " in cmd
    assert "learn eval --ckpt" in cmd and "--trials 4 --seed 2" in cmd and cmd.endswith(RESULT)


def test_curve_reads_finished_retrainings(tmp_path):
    for task, n, rate in (("b", 20, 0.5), ("a", 10, 0.1), ("a", 20, 0.6)):
        folder = tmp_path / "learn" / task / f"attempt-{n:06d}"
        folder.mkdir(parents=True)
        (folder / RESULT).write_text(json.dumps({"success_rate": rate, "trials": 20}))
    (tmp_path / "learn" / "a" / "attempt-000030").mkdir()  # still training
    rows = curve(tmp_path)
    assert [(r["task"], r["attempts"], r["success_rate"]) for r in rows] == [
        ("a", 10, 0.1), ("a", 20, 0.6), ("b", 20, 0.5)]


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="positive"):
        TrainEvery(every=0)
