"""Play in the simulated world: records, fallbacks, judges, interventions, resume and settings."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tether.data import EpisodeDataset
from tether.errors import ConfigError
from tether.interfaces import EvaluatorError, PlannerError, Verdict
from tether.play.config import PlayConfig
from tether.play.loop import PLAY_EPISODE_OFFSET
from tether.play.record import LOG_NAME, AttemptRecord, read_log
from tether.sim.play import sim_play_loop

pytestmark = pytest.mark.slow


@pytest.fixture
def setup(play_demos):
    return play_demos


PRIVILEGED = {"planner": "symbolic", "fallback_planner": "symbolic", "evaluator": "sim", "detector": "sim"}


def _config(out, demos, lib, attempts, **kw):
    return PlayConfig(out=Path(out), attempts=attempts, seed=1, demos=demos, library=lib,
                      correspondence="oracle", demos_per_task=2, **{**PRIVILEGED, **kw})


def _run(cfg, **kw):
    loop = sim_play_loop(cfg, **kw)
    try:
        return loop, loop.run()
    finally:
        loop.close()
        loop.world.close()


def test_short_play_run_records_every_executed_attempt(setup, tmp_path):
    demos, lib = setup
    _, stats = _run(_config(tmp_path, demos, lib, 3))
    assert stats.attempts == 3
    recs = read_log(tmp_path / LOG_NAME)
    assert [r.attempt for r in recs] == [0, 1, 2] and all(isinstance(r, AttemptRecord) for r in recs)
    ds = EpisodeDataset.open(tmp_path / "play")
    assert len(ds) == stats.executed
    for r in recs:
        assert r.task in ("pineapple-table-bowl", "pineapple-bowl-table")
        assert r.plan.planner == "symbolic" and r.plan.privileged and r.privileged
        assert r.detector == "sim" and r.act.correspondence == "oracle" and r.act.privileged
        if r.executed:
            assert r.judge.judge == "sim" and r.judge.privileged
            assert r.verdict == r.truth.success  # the sim judge is the simulator's truth
            assert r.act.arm in r.act.candidates and len(r.act.candidates) <= 3
            assert {"home", "observe", "decide", "execute", "commit"} <= set(r.timings)
            assert ds.episodes_meta()[r.episode]["success"] == r.verdict
        assert r.wall_s > 0
    # the rate is attempts over the wall-clock of the run, homing and writing included
    assert stats.wall_s == pytest.approx(sum(r.wall_s for r in recs))
    assert stats.successes == sum(r.success for r in recs)
    assert json.loads((tmp_path / "play_config.json").read_text())["world"]["kind"] == "sim"


class FailingPlanner:
    name = "broken-vlm"
    privileged = False

    def plan(self, observation, target, tasks):
        raise PlannerError("reply is not valid JSON: 'Sure! Here is [/INST] the plan'")


def test_planner_failure_falls_back_and_is_counted(setup, tmp_path):
    from tether.play.registry import PLANNERS

    demos, lib = setup
    PLANNERS.register("broken-vlm", lambda ctx: FailingPlanner(), overwrite=True)
    loop = sim_play_loop(_config(tmp_path, demos, lib, 1, planner="broken-vlm"))
    stats = loop.run()
    loop.close()
    loop.world.close()
    assert stats.attempts == 1 and stats.planner_failures == 1
    rec = read_log(tmp_path / LOG_NAME)[0]
    assert "[/INST]" in rec.plan.error and rec.plan.planner == "symbolic"


def test_resume_after_sigkill_loses_and_duplicates_nothing(setup, tmp_path):
    demos, lib = setup
    out = tmp_path / "run"
    code = (
        "from pathlib import Path; from tether.play.config import PlayConfig\n"
        "from tether.sim.play import sim_play_loop\n"
        f"cfg = PlayConfig(out=Path({str(out)!r}), attempts=4, seed=1, demos=Path({str(demos)!r}), "
        f"library=Path({str(lib)!r}), correspondence='oracle', demos_per_task=2, planner='symbolic', "
        "fallback_planner='symbolic', evaluator='sim', detector='sim')\n"
        "sim_play_loop(cfg).run()\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], env={**os.environ, "PYTHONUNBUFFERED": "1"})
    log = out / LOG_NAME
    deadline = time.time() + 240
    while time.time() < deadline and not (log.exists() and len(read_log(log)) >= 1):
        time.sleep(0.2)
    time.sleep(1.5)  # somewhere inside the next attempt
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = read_log(log)
    assert 1 <= len(done_before) < 4
    loop = sim_play_loop(_config(out, demos, lib, 4))
    assert loop.stats.attempts == len(done_before)  # counts resumed
    stats = loop.run()
    loop.close()
    loop.world.close()
    recs = read_log(log)
    assert [r.attempt for r in recs] == [0, 1, 2, 3]
    assert recs[: len(done_before)] == done_before  # nothing committed was rewritten
    ds = EpisodeDataset.open(out / "play")
    attempts_in_ds = [m["metadata"]["play"]["attempt"] for m in ds.episodes_meta()]
    assert len(attempts_in_ds) == len(set(attempts_in_ds)) == stats.executed
    assert sorted(attempts_in_ds) == [r.attempt for r in recs if r.executed]
    json.dumps(stats.summary())


def test_resuming_with_a_changed_setting_names_it(setup, tmp_path):
    demos, lib = setup
    _run(_config(tmp_path, demos, lib, 1))
    with pytest.raises(ConfigError, match=r"top_k: 3 -> 2"):
        sim_play_loop(_config(tmp_path, demos, lib, 2, top_k=2))
    # more attempts is not a change of settings; an explicit override goes on, and says so
    said = []
    loop = sim_play_loop(_config(tmp_path, demos, lib, 2, top_k=2), allow_changed=True, log=said.append)
    assert loop.changed == ["top_k: 3 -> 2"] and any("top_k" in m for m in said)
    loop.close()
    loop.world.close()


class YesVLM:
    """A background judge that always says yes: its verdicts are compared with the simulator's truth."""

    name = "yes-vlm"
    privileged = False
    asynchronous = True

    def __init__(self) -> None:
        self.calls = 0

    def judge(self, before, after, context):
        self.calls += 1
        assert set(before.images) == set(after.images) == {"left", "right", "wrist"}
        assert not hasattr(before, "objects")
        return Verdict(True, "looks done", self.name)


def test_background_verdicts_are_scored_against_truth(setup, tmp_path):
    from tether.play.report import write_report

    demos, lib = setup
    loop = sim_play_loop(_config(tmp_path, demos, lib, 2))
    judge = YesVLM()
    loop.judge = judge
    stats = loop.run()
    loop.close()
    loop.world.close()
    executed = [r for r in read_log(tmp_path / LOG_NAME) if r.executed]
    assert judge.calls == len(executed) and stats.successes == len(executed)
    assert all(r.judge.judge == "yes-vlm" and not r.judge.privileged and r.verdict is True for r in executed)
    rep = write_report(tmp_path)
    conf = rep["confusion"]
    assert conf["n"] == len(executed)
    assert conf["tp"] == sum(r.truth.success for r in executed)
    assert conf["fp"] == sum(not r.truth.success for r in executed)
    md = (tmp_path / "report" / "report.md").read_text()
    assert "judged successes" in md and "true successes" in md and "yes-vlm ×" in md
    assert (tmp_path / "report" / "cumulative.png").exists()


class BrokenJudge(YesVLM):
    name = "broken-vlm"

    def judge(self, before, after, context):
        raise EvaluatorError("reply is not valid JSON: '[/INST] done'")


def test_an_unjudged_rollout_is_stored_as_unjudged_not_failed(setup, tmp_path):
    demos, lib = setup
    loop = sim_play_loop(_config(tmp_path, demos, lib, 1))
    loop.judge = BrokenJudge()
    stats = loop.run()
    loop.close()
    loop.world.close()
    rec = read_log(tmp_path / LOG_NAME)[0]
    assert rec.executed and rec.verdict is None and "[/INST]" in rec.judge.error
    assert stats.unjudged == 1 and stats.evaluator_failures == 1 and stats.successes == 0
    meta = EpisodeDataset.open(tmp_path / "play").episodes_meta()[rec.episode]
    assert meta["success"] is None
    assert rec.truth.success is not None  # the simulator still knows what happened


def test_correspondence_judge_judges_attempts(setup, tmp_path):
    demos, lib = setup
    _, stats = _run(_config(tmp_path, demos, lib, 2, evaluator="correspondence"))
    recs = [r for r in read_log(tmp_path / LOG_NAME) if r.executed]
    assert stats.attempts == 2 and recs
    for r in recs:
        assert r.judge.judge == "correspondence" and "from the release point" in r.judge.reason
        assert r.judge.privileged  # its matcher is the oracle
        assert isinstance(r.verdict, bool) and isinstance(r.truth.success, bool)


def test_no_progress_is_an_intervention_only_when_nothing_changes(setup, tmp_path):
    import copy

    from tether.play.record import PlanStep, TruthStep

    demos, lib = setup
    loop = sim_play_loop(_config(tmp_path, demos, lib, 1))
    det = loop.detector
    scene = loop.truth.object_state()

    def rec(i, s, success=False):
        return AttemptRecord(i, PlanStep("t", (), "symbolic", True), None, None,
                             TruthStep(success, None, None, s), "sim", True)

    recent = [rec(i, scene) for i in range(7)]
    assert det.stuck(recent, progress=False)
    assert not det.stuck(recent, progress=True)
    moved = copy.deepcopy(scene)
    moved["pineapple"]["position"][0] += 0.05
    assert not det.stuck([rec(0, moved), *recent[1:]], progress=False)
    assert not det.stuck([*recent[:3], rec(3, scene, success=True), *recent[4:]], progress=False)
    loop.close()
    loop.world.close()


def test_a_success_that_needed_an_intervention_does_not_join_the_library(setup, tmp_path):
    demos, lib = setup
    loop = sim_play_loop(_config(tmp_path, demos, lib, 3, add_successes=True))
    loop.run()
    wins = [r for r in loop.records if r.success and r.episode is not None]
    assert wins, "the oracle policy should succeed at least once in 3 attempts"
    r = wins[0]
    task, arm = r.task, f"play:{r.episode}"
    assert arm in loop.arms[task]  # an ordinary success joined
    # forget it, then fold the same attempt back in as one after which the scene was reset
    del loop.arms[task][arm]
    loop.summaries[task] = [d for d in loop.summaries[task] if d.episode < PLAY_EPISODE_OFFSET]
    loop._apply(dataclasses.replace(r, intervention="pineapple is lying on its side"))
    assert arm not in loop.arms[task]
    loop._apply(r)
    assert arm in loop.arms[task]
    loop.close()
    loop.world.close()


def test_play_that_sees_for_itself(setup, tmp_path):
    """The non-privileged stack: vision planner, judge and detector, the dense matcher's
    correspondences (torch is installed here); the simulator only scores (the truth in each
    record), and every record says so."""
    demos, lib = setup
    cfg = PlayConfig(out=tmp_path, attempts=2, seed=2, demos=demos, library=lib, demos_per_task=2)
    assert (cfg.planner, cfg.evaluator, cfg.detector, cfg.correspondence) == ("vision",) * 3 + ("dense",)
    _, stats = _run(cfg)
    recs = read_log(tmp_path / LOG_NAME)
    assert stats.attempts == 2 and stats.privileged_attempts == 0
    for r in recs:
        assert not r.privileged and r.plan.planner == "vision" and r.detector == "vision"
        assert r.seen is not None and set(r.seen) == {"fruit", "container"}
        assert r.truth is not None and r.truth.before is not None  # scored, never steering
        if r.executed:
            assert r.judge.judge == "vision" and isinstance(r.verdict, bool)


def test_spread_dropoffs_set_the_object_down_where_play_chose(setup, tmp_path):
    """Placements on the table go to play's chosen spots (inside the demos' box, recorded, read
    back), and the simulator finds the object there."""
    import numpy as np

    demos, lib = setup
    cfg = _config(tmp_path, demos, lib, 4, spread_dropoffs=True)
    loop, _ = _run(cfg)
    region = loop.runner.spreader.region("pineapple-bowl-table")
    recs = read_log(tmp_path / LOG_NAME)
    placed = [r for r in recs if r.executed and r.task == "pineapple-bowl-table"]
    assert placed and region is not None
    for r in placed:
        spot = np.array(r.act.place_at)
        assert isinstance(r.act.place_at, tuple) and np.all(spot >= region.lo) and np.all(spot <= region.hi)
        if r.truth.success:
            fruit = np.array(r.truth.scene["pineapple"]["position"][:2])
            assert np.linalg.norm(fruit - spot) < 0.04
    others = [r for r in recs if r.act is not None and r.task == "pineapple-table-bowl"]
    assert all(r.act.place_at is None for r in others)  # into a container: the demo's own drop-off
