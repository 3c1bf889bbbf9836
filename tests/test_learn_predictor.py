"""ChunkPolicy: the frozen fast path acts as the eager one, and each new frame is encoded once."""

import numpy as np
import pytest
import torch

from learn_data import CAMERAS, HOME, QUAT, make_dataset, render, target_of, tiny_config, tiny_train
from test_learn_rollout import CALIB
from tether.learn.config import InferenceConfig
from tether.learn.errors import LearnError
from tether.learn.predictor import ChunkPolicy
from tether.learn.train import train
from tether.world import Observation, RobotState


def obs(k: int) -> Observation:
    """A distinct look per k: the target square and the TCP both move."""
    robot = RobotState(HOME + 0.01 * k, QUAT.copy(), 0.08, False, np.zeros(7))
    return Observation({c: render(target_of(k), i) for i, c in enumerate(CAMERAS)}, CALIB, robot, k / 15,
                       f"obs-{k}")


@pytest.fixture(scope="module", params=["cnn", "efficientnet-lite0"])
def ckpt(request, tmp_path_factory):
    root = tmp_path_factory.mktemp(f"pred-{request.param}")
    data = make_dataset(root / "ds", episodes=2, extra=False)
    train([data], root / "ckpt", tiny_config(request.param), tiny_train(steps=4), show_progress=False)
    threads = torch.get_num_threads()
    yield root / "ckpt"
    torch.set_num_threads(threads)


class Counting:
    """Wraps an encoder's precompute and records the batch size of every call."""

    def __init__(self, policy: ChunkPolicy) -> None:
        self.calls: list[int] = []
        self.real = policy.model.encoder.precompute
        policy.model.encoder.precompute = self  # type: ignore[method-assign]

    def __call__(self, frames):
        self.calls.append(len(frames))
        return self.real(frames)


def test_frozen_acts_as_eager(ckpt):
    fast, slow = ChunkPolicy(ckpt), ChunkPolicy(ckpt, InferenceConfig(freeze=False))
    for k in range(3):
        fast.reset(seed=k)
        slow.reset(seed=k)
        history = [obs(k), obs(k + 1)]
        np.testing.assert_allclose(fast.act(history), slow.act(history), atol=1e-5)


def test_cached_frames_give_the_actions_of_encoding_afresh(ckpt):
    policy, fresh = ChunkPolicy(ckpt), ChunkPolicy(ckpt)
    count = Counting(policy)
    policy.act([obs(0)])  # the first chunk: one look, used twice
    assert count.calls == [len(CAMERAS)]
    policy.act([obs(0), obs(1)])  # obs(0) is cached: only obs(1) is encoded, its cameras in one call
    assert count.calls == [len(CAMERAS)] * 2
    policy.generator.manual_seed(7)
    fresh.generator.manual_seed(7)
    np.testing.assert_array_equal(policy.act([obs(1), obs(2)]), fresh.act([obs(1), obs(2)]))
    assert count.calls == [len(CAMERAS)] * 3
    policy.reset()
    policy.act([obs(1), obs(2)])  # reset forgets: both looks again
    assert count.calls == [len(CAMERAS)] * 5


def test_cameras_of_different_sizes_are_encoded_one_by_one(ckpt):
    policy = ChunkPolicy(ckpt)
    count = Counting(policy)
    o = obs(0)
    big = {**o.images, CAMERAS[1]: np.repeat(np.repeat(o.images[CAMERAS[1]], 2, 0), 2, 1)}
    actions = policy.act([Observation(big, CALIB, o.robot, 0.0, "big")])
    assert count.calls == [1, 1] and actions.shape == (8, 8)


def test_defaults_and_bad_settings(ckpt):
    policy = ChunkPolicy(ckpt)
    assert torch.get_num_threads() == 1 and policy.inference.freeze
    assert ChunkPolicy(ckpt, InferenceConfig(inference_steps=3)).config.diffusion.inference_steps == 3
    with pytest.raises(LearnError, match=r"inference_steps must lie in 1\.\.100"):
        ChunkPolicy(ckpt, InferenceConfig(inference_steps=101))
    with pytest.raises(LearnError, match="threads must be >= 1"):
        InferenceConfig(threads=0)


def test_action_steps_override_executes_a_prefix_of_the_same_chunk(ckpt):
    full, short = ChunkPolicy(ckpt), ChunkPolicy(ckpt, InferenceConfig(action_steps=3))
    assert (full.action_steps, short.action_steps) == (8, 3)
    full.reset(seed=5)
    short.reset(seed=5)
    history = [obs(0), obs(1)]
    np.testing.assert_array_equal(short.act(history), full.act(history)[:3])
    most = full.config.data.horizon - full.obs_steps + 1
    assert ChunkPolicy(ckpt, InferenceConfig(action_steps=most)).act(history).shape == (most, 8)
    with pytest.raises(LearnError, match="exceeds what a chunk predicts"):
        ChunkPolicy(ckpt, InferenceConfig(action_steps=most + 1))
    with pytest.raises(LearnError, match="action_steps must be >= 1"):
        InferenceConfig(action_steps=0)
