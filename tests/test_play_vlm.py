"""Play with a VLM planner and judge against the project's stand-in server on 127.0.0.1, with
faults: nothing crashes, nothing committed is lost, every fault is counted, and the dataset's
success flags are what the judge said (or unjudged)."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tether.cli import app
from tether.data import EpisodeDataset
from tether.play.config import PlayConfig
from tether.play.record import LOG_NAME, read_log
from tether.sim.play import sim_play_loop
from tether.vlm.standin import StandinVLM

pytestmark = pytest.mark.slow

FAST = {"timeout_s": 5.0, "budget_s": 10.0, "max_attempts": 2, "backoff_s": 0.0}  # loose: CI may be busy


def _vlm_config(out, demos, lib, attempts, backend, url, **extra):
    opts = {"base_url": url, "model": "standin", **FAST, **extra}
    return PlayConfig(out=Path(out), attempts=attempts, seed=1, demos=demos, library=lib,
                      correspondence="oracle", demos_per_task=2, planner=backend, evaluator=backend,
                      fallback_planner="symbolic", detector="sim", planner_options=dict(opts),
                      evaluator_options=dict(opts))


def _play(cfg):
    loop = sim_play_loop(cfg)
    try:
        return loop.run()
    finally:
        loop.close()
        loop.world.close()


def _check_dataset(out, recs):
    ds = EpisodeDataset.open(Path(out) / "play")
    executed = [r for r in recs if r.executed]
    assert len(ds) == len(executed)  # every rollout committed, none twice
    for r in executed:
        assert ds.episodes_meta()[r.episode]["success"] == r.verdict  # True/False, or None: unjudged


def test_openai_play_survives_every_fault_and_counts_it(play_demos, tmp_path):
    demos, lib = play_demos
    with StandinVLM(hang_s=20.0) as server:
        server.push("429:0", "markup", "malformed", "bad-body", "hang", to="plan")
        server.push("markup", "malformed", "429:0", "ok", "bad-json", "bad-json", to="verdict")
        stats = _play(_vlm_config(tmp_path, demos, lib, 4, "openai", server.openai_base_url))
    recs = read_log(tmp_path / LOG_NAME)
    assert [r.attempt for r in recs] == [0, 1, 2, 3] and stats.attempts == 4
    p0, p1, p2, p3 = (r.plan for r in recs)
    assert p0.error is None and p0.retries == ("http 429",) and p0.calls == 2 and p0.planner == "openai"
    assert p0.network["images"] == 2 and not p0.privileged
    assert p1.failure == "malformed" and p1.planner == "symbolic"  # the fallback planned
    assert p2.failure == "timeout" and p2.retries == ("bad body",)
    assert p3.error is None and p3.retries == ()
    assert stats.planner_failures == 2
    assert stats.summary()["planner_failures_by_reason"] == {"malformed": 1, "timeout": 1}
    judged = [r.judge for r in recs if r.executed]
    assert judged, "the oracle policy executes at least one rollout in 4 attempts"
    expected = [(bool, None), (None, "malformed"), (bool, None), (None, "bad body")]
    for j, (kind, failure) in zip(judged, expected, strict=False):
        assert j.judge == "openai" and not j.privileged
        if kind is None:
            assert j.verdict is None and j.failure == failure
        else:
            assert isinstance(j.verdict, bool) and j.failure is None
    assert judged[0].network["images"] == 6  # both static views and the wrist, before and after
    assert stats.unjudged == sum(j.verdict is None for j in judged)
    _check_dataset(tmp_path, recs)


def test_gemini_play_through_the_sdk_with_a_base_url(play_demos, tmp_path, monkeypatch):
    monkeypatch.setenv("GEMINI_API_KEY", "not-a-real-key")
    demos, lib = play_demos
    with StandinVLM() as server:
        server.push("503", to="plan")
        server.push("markup", to="verdict")
        stats = _play(_vlm_config(tmp_path, demos, lib, 2, "gemini", server.gemini_base_url))
        assert all(r.auth == "x-goog-api-key" for r in server.requests)
    recs = read_log(tmp_path / LOG_NAME)
    assert stats.attempts == 2 and recs[0].plan.retries == ("http 503",) and recs[0].plan.planner == "gemini"
    _check_dataset(tmp_path, recs)


def test_cli_prints_bracketed_replies_verbatim_and_goes_on(play_demos, tmp_path):
    """A llama-style ``[/INST]`` reply used to crash ``tether play`` through Rich markup."""
    demos, lib = play_demos
    out = tmp_path / "cli"
    with StandinVLM() as server:
        server.push("markup-only", to="plan")
        url = server.openai_base_url
        args = ["play", "--out", str(out), "--attempts", "1", "--seed", "1", "--demos", str(demos),
                "--library", str(lib), "--correspondence", "oracle", "--demos-per-task", "2",
                "--planner", "openai", "--evaluator", "openai", "--vlm-timeout", "2", "--vlm-budget", "4",
                "--fallback-planner", "symbolic", "--detector", "sim",
                "--planner-option", f"base_url={url}", "--planner-option", "model=standin",
                "--evaluator-option", f"base_url={url}", "--evaluator-option", "model=standin", "--json"]
        r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    assert "[/INST]" in r.output  # the planner's error, quoted as it came
    last = json.loads(r.stdout.strip().splitlines()[-1])
    assert last["planner"] == "openai" and last["planner_failures"] == 1
    assert {"evaluator", "correspondence", "privileged", "unjudged"} <= set(last)
    saved = json.loads((out / "play_config.json").read_text())
    assert saved["planner_options"]["timeout_s"] == 2 and saved["planner_options"]["budget_s"] == 4
