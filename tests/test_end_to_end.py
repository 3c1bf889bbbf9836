"""Record demos, summarise them (with the disk cache), and run the policy in the simulator."""

import numpy as np
import pytest

from tether.data import EpisodeDataset
from tether.sim.demos import record_demos
from tether.sim.evaluation import evaluate_policy, run_with_pictures
from tether.summary import CACHE_DIR, load_summaries, summarize

pytestmark = pytest.mark.slow  # simulated rollouts: minutes on 2 cores

TASK = "pineapple-table-bowl"


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("demos") / "ds"
    res = record_demos(TASK, 3, 0, root)
    assert res.successes == 3 and res.episodes == [0, 1, 2]
    return root


def test_summaries_are_cached_and_keyed_by_content(demos):
    first = load_summaries(demos, TASK)
    files = sorted((demos / CACHE_DIR / "summaries").glob("*.npz"))
    assert len(first) == 3 and len(files) == 3
    again = load_summaries(demos, TASK)
    assert np.array_equal(first[1].actions, again[1].actions)
    assert np.array_equal(first[1].images["left"], again[1].images["left"])
    s = first[0]
    assert s.waypoint_idx.tolist() == (np.flatnonzero(np.diff(s.actions[:, 7]) != 0) + 1).tolist()
    assert s.keypoints["left"].shape == (2, 2)
    # another extractor is another cache entry, with the final pose as an extra waypoint
    alt = load_summaries(demos, TASK, extractor="toggles+final")
    assert len(alt[0].waypoint_idx) == 3
    assert len(list((demos / CACHE_DIR / "summaries").glob("*.npz"))) == 6


def test_changed_demo_changes_its_summary(demos):
    ep = EpisodeDataset.open(demos).read(0)
    s0 = summarize(ep, 0)
    ep.actions[:, 1] += 0.01
    s1 = summarize(ep, 0)
    assert not np.allclose(s0.waypoints, s1.waypoints)
    # a summary owns its first frames: holding it must not keep the episode's video alive
    assert not np.shares_memory(s0.images["left"], ep.frames["left"])


def test_oracle_rollout_succeeds_and_pictures_are_written(demos, tmp_path):
    res = evaluate_policy(TASK, demos, trials=2, seed=0, policy="tether", correspondence="oracle")
    assert res.trials == 2 and res.successes >= 1
    assert res.summary()["success_rate"] == res.successes / 2
    rep = run_with_pictures(TASK, demos, tmp_path, seed=0, correspondence="oracle", video=False)
    assert rep["success"], rep.get("reason")
    for name in ("correspondences.png", "trajectory.png", "rollout.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_replay_is_not_warped(demos):
    res = evaluate_policy(TASK, demos, trials=2, seed=0, policy="replay", correspondence="oracle")
    assert res.trials == 2 and all(r.source in (0, 1, 2) for r in res.results)


def test_demos_from_another_world_are_caught(demos):
    import dataclasses

    from tether.errors import DatasetError
    from tether.sim.config import load_config
    from tether.sim.demos import ensure_demos, scene_mismatch

    cfg = load_config()
    assert EpisodeDataset.open(demos).episodes_meta()[0]["metadata"]["scene"] == cfg.fingerprint()
    assert scene_mismatch(demos, cfg) is None
    objs = dict(cfg.objects)
    objs["bowl"] = dataclasses.replace(objs["bowl"], bottom_radius=0.05)
    other = dataclasses.replace(cfg, objects=objs)
    assert "another world" in (scene_mismatch(demos, other) or "")
    n = len(EpisodeDataset.open(demos))
    with pytest.raises(DatasetError, match="another world"):
        ensure_demos(TASK, 5, 0, demos, config=other)  # topping up would mix two worlds
    assert len(EpisodeDataset.open(demos)) == n
    with pytest.warns(UserWarning, match="another world"):
        evaluate_policy(TASK, demos, trials=1, policy="replay", correspondence="oracle", config=other)
