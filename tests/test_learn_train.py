"""Training: the loss falls on a tiny dataset, checkpoints load back, a killed run resumes exactly."""

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from learn_data import make_dataset, tiny_config, tiny_train
from tether.learn import checkpoint as ck
from tether.learn import train as train_mod
from tether.learn.errors import LearnError
from tether.learn.predictor import ChunkPolicy
from tether.learn.train import ema_decay, lr_factor, train


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("learn") / "ds", episodes=4)


def test_schedules():
    cfg = tiny_train(steps=100, warmup_steps=10)
    assert lr_factor(0, cfg) == pytest.approx(0.1) and lr_factor(9, cfg) == pytest.approx(1.0)
    assert lr_factor(55, cfg) == pytest.approx(0.5) and lr_factor(100, cfg) == pytest.approx(0.0)
    assert ema_decay(0, cfg) < 0.2 and ema_decay(10_000, cfg) == cfg.ema_decay


@pytest.mark.parametrize("encoder", ["cnn", "efficientnet-lite0"])
def test_loss_goes_down_and_checkpoint_acts(data, tmp_path, encoder):
    out = tmp_path / "ckpt"
    res = train([data], out, tiny_config(encoder), tiny_train(steps=80), show_progress=False)
    log = [json.loads(x) for x in (out / "train_log.jsonl").read_text().splitlines()]
    assert res.steps == 80 and res.episodes == 4 and res.frames == 96 and res.cpu_s > 0
    assert log[-1]["loss"] < 0.9 * log[0]["loss"], log  # mean epsilon-MSE over steps 71-80 vs 1-10
    for name in (ck.CONFIG, ck.STATS, ck.EPISODES, ck.WEIGHTS, ck.PROGRESS):
        assert (out / name).is_file()
    assert json.loads((out / ck.PROGRESS).read_text())["done"] is True
    policy = ChunkPolicy(out)
    assert policy.task == "reach" and policy.cameras == ("left", "right")
    from test_learn_rollout import observation

    actions = policy.act([observation(0), observation(1)])
    assert actions.shape == (8, 8) and np.all(np.isfinite(actions))
    np.testing.assert_allclose(np.linalg.norm(actions[:, 3:7], axis=1), 1.0, atol=1e-9)
    assert set(np.unique(actions[:, 7])) <= {0.0, 1.0}


def test_killed_run_resumes_to_the_same_weights(data, tmp_path, monkeypatch):
    cfg, tcfg = tiny_config(), tiny_train(steps=20)
    train([data], tmp_path / "whole", cfg, tcfg, show_progress=False)

    real = ck.save_resume
    calls = []

    def kill_after_first(*args, **kwargs):
        real(*args, **kwargs)
        calls.append(1)
        raise KeyboardInterrupt  # the process dies right after its step-10 checkpoint

    monkeypatch.setattr(train_mod.ck, "save_resume", kill_after_first)
    with pytest.raises(KeyboardInterrupt):
        train([data], tmp_path / "split", cfg, tcfg, show_progress=False)
    monkeypatch.setattr(train_mod.ck, "save_resume", real)
    assert (tmp_path / "split" / ck.RESUME / "latest").read_text().strip() == "step-0000010"
    res = train([data], tmp_path / "split", cfg, tcfg, show_progress=False)
    assert res.resumed_from == 10
    a = ck.load_weights(tmp_path / "whole" / ck.WEIGHTS)
    b = ck.load_weights(tmp_path / "split" / ck.WEIGHTS)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_resume_with_other_settings_is_refused(data, tmp_path):
    out = tmp_path / "ckpt"
    train([data], out, tiny_config(), tiny_train(steps=10), show_progress=False)
    with pytest.raises(LearnError, match=r"train\.steps \(saved 10, given 20\)"):
        train([data], out, tiny_config(), tiny_train(steps=20), show_progress=False)
    with pytest.raises(LearnError, match=r"policy\.encoder"):
        train([data], out, replace(tiny_config(), encoder=replace(tiny_config().encoder, features=8)),
              tiny_train(steps=10), show_progress=False)
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "file").write_text("x")
    with pytest.raises(LearnError, match="not empty and holds no checkpoint"):
        train([data], junk, tiny_config(), tiny_train(steps=10), show_progress=False)


def test_missing_weights_is_a_clear_error(tmp_path):
    with pytest.raises(LearnError, match=r"config\.json is missing"):
        ChunkPolicy(tmp_path)


def test_a_growing_dataset_does_not_change_a_run(tmp_path):
    from learn_data import make_episode
    from tether.data import EpisodeDataset

    data = make_dataset(tmp_path / "ds", episodes=2, extra=False)
    cfg, tcfg = tiny_config(), tiny_train(steps=10)
    train([data], tmp_path / "a", cfg, tcfg, show_progress=False)
    EpisodeDataset.open(data).append(make_episode(7))  # play commits another success meanwhile
    assert train([data], tmp_path / "a", cfg, tcfg, show_progress=False).episodes == 2  # same selection
    assert train([data], tmp_path / "b", cfg, tcfg, show_progress=False).episodes == 3  # a new run sees it


def test_until_step_pauses_a_run_that_resumes_to_the_same_weights(data, tmp_path):
    cfg, tcfg = tiny_config(), tiny_train(steps=20, checkpoint_every=7)
    whole = train([data], tmp_path / "whole", cfg, tcfg, show_progress=False)
    part = train([data], tmp_path / "part", cfg, tcfg, show_progress=False, until_step=12)
    assert part.steps == 12 and not json.loads((tmp_path / "part" / ck.PROGRESS).read_text())["done"]
    rest = train([data], tmp_path / "part", cfg, tcfg, show_progress=False)
    assert whole.steps == rest.steps == 20 and rest.resumed_from == 12
    a, b = ck.load_weights(tmp_path / "whole" / ck.WEIGHTS), ck.load_weights(tmp_path / "part" / ck.WEIGHTS)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_init_warm_starts_from_a_finished_checkpoint(data, tmp_path):
    cfg = tiny_config()
    first = tmp_path / "first"
    train([data], first, cfg, tiny_train(steps=20), show_progress=False)
    # zero steps of a warm start would be the init itself: one step moves it only a little
    warm = train([data], tmp_path / "warm", cfg, tiny_train(steps=1, lr=1e-9), show_progress=False,
                 init=first)
    a, b = ck.load_weights(first / ck.WEIGHTS), ck.load_weights(tmp_path / "warm" / ck.WEIGHTS)
    train([data], tmp_path / "cold", cfg, tiny_train(steps=1, lr=1e-9), show_progress=False)
    cold = ck.load_weights(tmp_path / "cold" / ck.WEIGHTS)
    name = next(k for k in a if a[k].dtype.is_floating_point and a[k].numel() > 100)
    assert torch.allclose(a[name], b[name], atol=1e-6) and not torch.allclose(a[name], cold[name], atol=1e-3)
    assert warm.resumed_from == 0 and warm.steps == 1
    meta = json.loads((tmp_path / "warm" / ck.CONFIG).read_text())
    assert meta["init"]["checkpoint"] == str(first.resolve()) and meta["init"]["steps"] == 20
    assert (tmp_path / "warm" / ck.STATS).read_text() == (first / ck.STATS).read_text()
    # resuming the warm run needs the same init; a cold resume of it is refused
    with pytest.raises(LearnError, match="init"):
        train([data], tmp_path / "warm", cfg, tiny_train(steps=1, lr=1e-9), show_progress=False)


def test_init_must_be_finished_and_of_the_same_config(data, tmp_path):
    cfg = tiny_config()
    part = tmp_path / "part"
    train([data], part, cfg, tiny_train(steps=20), show_progress=False, until_step=10)
    with pytest.raises(LearnError, match="has not finished"):
        train([data], tmp_path / "a", cfg, tiny_train(steps=5), show_progress=False, init=part)
    other = replace(cfg, encoder=replace(cfg.encoder, features=8))
    with pytest.raises(LearnError, match=r"another policy config: policy\.encoder"):
        train([data], tmp_path / "b", other, tiny_train(steps=5), show_progress=False, init=part)
    with pytest.raises(LearnError, match="another checkpoint folder"):
        train([data], part, cfg, tiny_train(steps=20), show_progress=False, init=part)
