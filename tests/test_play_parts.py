"""Target sampling and the UCB bandit."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tether.play.bandit import UCBBandit
from tether.play.targets import sample_target, target_probabilities

TASKS = ["a", "b", "c"]


def test_softmax_over_negated_successes():
    p = target_probabilities({"a": 0, "b": 10, "c": 20}, TASKS, temperature=10)
    assert np.allclose(p, np.exp([0, -1, -2]) / np.exp([0, -1, -2]).sum())
    assert np.allclose(target_probabilities({}, TASKS), 1 / 3)
    with pytest.raises(ValueError):
        target_probabilities({}, TASKS, temperature=0)


def test_sampling_prefers_rare_tasks():
    rng = np.random.default_rng(0)
    draws = [sample_target(rng, {"a": 50, "b": 0, "c": 50}, TASKS) for _ in range(300)]
    assert draws.count("b") > 250


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(0, 200), min_size=3, max_size=3), st.floats(0.5, 50))
def test_probabilities_are_a_distribution_ordered_by_rarity(counts, temp):
    p = target_probabilities(dict(zip(TASKS, counts, strict=True)), TASKS, temp)
    assert np.isclose(p.sum(), 1) and np.all(p > 0)
    order = np.argsort(counts, kind="stable")
    assert np.all(np.diff(p[order]) <= 1e-12)


def test_ucb_untried_first_then_best():
    b = UCBBandit()
    rng = np.random.default_rng(0)
    arms = ["d0", "d1", "d2", "d3"]
    b.update("t", "d0", 1.0)
    b.update("t", "d1", 0.0)
    top = b.select("t", arms, 2, rng)
    assert set(top) == {"d2", "d3"}  # untried arms come first
    for a in ("d2", "d3"):
        b.update("t", a, 0.0)
    assert b.select("t", arms, 1, rng) == ["d0"]


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 4), st.booleans()), min_size=1, max_size=80))
def test_ucb_scores_match_the_formula_and_window(history):
    b = UCBBandit(c=0.5, window=8)
    for arm, r in history:
        b.update("t", f"d{arm}", float(r))
    arms = [f"d{i}" for i in range(5)]
    s = b.scores("t", arms)
    t = len(history)
    for i in range(5):
        rs = [float(r) for a, r in history if a == i][-8:]
        if not rs:
            assert s[f"d{i}"] == np.inf
        else:
            expect = np.mean(rs) + 0.5 * np.sqrt(2 * np.log(max(t, 1)) / len(rs))
            assert s[f"d{i}"] == pytest.approx(expect)
    again = UCBBandit.from_dict(b.to_dict())
    assert again.scores("t", arms) == s


def test_ucb_ties_are_broken_at_random():
    b = UCBBandit()
    picks = {b.select("t", ["x", "y", "z"], 1, np.random.default_rng(s))[0] for s in range(30)}
    assert picks == {"x", "y", "z"}


def test_only_privileged_components_see_the_truth():
    from tether.play.registry import PLANNERS, BuildContext
    from tether.tasks import TaskLibrary

    seen = {}
    PLANNERS.register("test-plain", lambda ctx: seen.setdefault("plain", ctx.truth), overwrite=True)
    PLANNERS.register("test-priv", lambda ctx: seen.setdefault("priv", ctx.truth), privileged=True,
                      overwrite=True)
    truth = object()
    ctx = BuildContext(TaskLibrary.default(), world=None, truth=truth)  # type: ignore[arg-type]
    PLANNERS.make("test-plain", ctx)
    PLANNERS.make("test-priv", ctx)
    assert seen == {"plain": None, "priv": truth}
    assert PLANNERS.is_privileged("test-priv") and not PLANNERS.is_privileged("test-plain")
    assert ctx.truth is truth  # the caller's context is left as it was


def test_a_run_saved_before_a_setting_existed_resumes_with_its_default(tmp_path):
    import json

    from tether.errors import ConfigError
    from tether.play.config import CONFIG_NAME, PlayConfig, check_or_save

    cfg = PlayConfig(out=tmp_path, attempts=5)
    check_or_save(cfg, {"kind": "sim"})
    saved = json.loads((tmp_path / CONFIG_NAME).read_text())
    for k in ("spread_dropoffs", "spread"):  # written by a tether that did not have them
        saved.pop(k)
    (tmp_path / CONFIG_NAME).write_text(json.dumps(saved))
    assert check_or_save(cfg, {"kind": "sim"}) == []
    with pytest.raises(ConfigError, match="spread_dropoffs: False -> True"):
        check_or_save(PlayConfig(out=tmp_path, attempts=5, spread_dropoffs=True), {"kind": "sim"})
