"""Episode selection (task, success, datasets that must agree) and the windows cut from episodes."""

import numpy as np
import pytest

from learn_data import CAMERAS, make_dataset, make_episode, tiny_config
from tether.data import EpisodeDataset
from tether.learn.encoders import make_encoder
from tether.learn.errors import LearnError
from tether.learn.windows import TrainingData, select_episodes


def test_selects_successes_of_the_task(tmp_path):
    root = make_dataset(tmp_path / "ds", episodes=3)
    cfg = tiny_config().data
    refs, fps = select_episodes([root], "reach", cfg)
    assert [r.index for r in refs] == [0, 1, 2] and fps == 15
    from dataclasses import replace

    assert len(select_episodes([root], "reach", replace(cfg, success_only=False))[0]) == 4
    assert len(select_episodes([root, root], "reach", replace(cfg, max_episodes=4))[0]) == 4


def test_errors_name_the_problem(tmp_path):
    root = make_dataset(tmp_path / "ds", episodes=2)
    cfg = tiny_config().data
    with pytest.raises(LearnError, match=r"no successful episodes of task 'fly'.*reach 2/3 successful"):
        select_episodes([root], "fly", cfg)
    with pytest.raises(LearnError, match="at least one dataset"):
        select_episodes([], "reach", cfg)
    from dataclasses import replace

    with pytest.raises(LearnError, match="no camera 'wrist'"):
        select_episodes([root], "reach", replace(cfg, cameras=("left", "wrist")))
    other = EpisodeDataset.create(tmp_path / "other", 15, {"left": (24, 32), "right": (48, 64)})
    with pytest.raises(LearnError, match=r"camera 'left' is \(24, 32\)"):
        select_episodes([root, other.root], "reach", cfg)
    with pytest.raises(LearnError, match="cannot read training data"):
        select_episodes([tmp_path / "nothing"], "reach", cfg)
    info = (root / "meta" / "info.json")
    import json

    d = json.loads(info.read_text())
    d["features"]["action"]["shape"] = [7]
    info.write_text(json.dumps(d))
    with pytest.raises(LearnError, match=r"'action' must have shape \[8\].*got \[7\]"):
        select_episodes([root], "reach", cfg)


def test_windows_pad_at_both_ends(tmp_path):
    root = make_dataset(tmp_path / "ds", episodes=1, extra=False)
    cfg = tiny_config()
    enc = make_encoder(cfg.encoder, cfg.data.image_size)
    refs, _ = select_episodes([root], "reach", cfg.data)
    td = TrainingData(refs, cfg.data, enc)
    assert len(td) == 24 and td.frames == 24
    items, prop, act = td.window(0, 0)
    assert items[0].shape == (2, 48, 64, 3) and prop.shape == (2, 10) and act.shape == (16, 10)
    np.testing.assert_array_equal(act[0], act[1])  # t-1 before the start repeats row 0
    _, _, act_end = td.window(0, 23)
    np.testing.assert_array_equal(act_end[1], act_end[-1])  # past the end repeats the last row
    assert np.abs(np.concatenate(td._nactions)).max() <= 1.0 + 1e-6
    batch = td.sample(5, np.random.default_rng(0))
    assert batch["items"].shape == (5, 2, len(CAMERAS), 48, 64, 3) and batch["action"].shape == (5, 16, 10)
    make_episode(0)  # helper stays importable


def test_cache_is_reused_and_keyed_by_content(tmp_path):
    root = make_dataset(tmp_path / "ds", episodes=1, extra=False)
    cfg = tiny_config()
    enc = make_encoder(cfg.encoder, cfg.data.image_size)
    calls = []
    real = enc._precompute
    enc._precompute = lambda f: (calls.append(len(f)), real(f))[1]
    refs, _ = select_episodes([root], "reach", cfg.data)
    TrainingData(refs, cfg.data, enc)
    TrainingData(refs, cfg.data, enc)
    assert calls == [24, 24]  # once per camera, then read from disk
    files = sorted((root / ".tether-cache" / "learn").rglob("*.npy"))
    assert len(files) == 2 and all(f.name.startswith("ep000000-") for f in files)
