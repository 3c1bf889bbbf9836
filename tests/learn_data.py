"""A tiny synthetic reaching dataset for the learner's tests: a bright square in each camera shows
where the target is, and the actions move the TCP there in a straight line."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tether.data import EpisodeDataset
from tether.episode import Episode
from tether.geometry import CameraCalibration, intrinsics_from_fovy, look_at

SIZE = (48, 64)  # (h, w)
CAMERAS = ("left", "right")
HOME = np.array([0.5, 0.0, 0.3])
QUAT = np.array([0.0, 1.0, 0.0, 0.0])  # gripper pointing down


def target_of(k: int) -> np.ndarray:
    rng = np.random.default_rng(k)
    return HOME + np.r_[rng.uniform(-0.1, 0.1, 2), -0.1]


def render(target: np.ndarray, cam: int) -> np.ndarray:
    img = np.full((*SIZE, 3), 40, np.uint8)
    u = int(np.clip(32 + (target[1] - HOME[1]) * 200 * (1 if cam == 0 else -1), 4, 59))
    v = int(np.clip(24 + (target[0] - HOME[0]) * 150, 4, 43))
    img[v - 4 : v + 4, u - 4 : u + 4] = (230, 200, 40)
    return img


def make_episode(k: int, task: str = "reach", success: bool = True, length: int = 24,
                 metadata: dict | None = None) -> Episode:
    target = target_of(k)
    s = np.linspace(0, 1, length)[:, None]
    pos = HOME + s * (target - HOME)
    grip = (np.arange(length) >= length * 3 // 4).astype(float)[:, None]
    actions = np.c_[pos, np.tile(QUAT, (length, 1)), grip]
    state = np.zeros((length, 15))
    state[:, 7] = 0.08 - 0.06 * grip[:, 0]
    state[1:, 8:11] = pos[:-1]
    state[0, 8:11] = HOME
    state[:, 11:15] = QUAT
    frames = {c: np.stack([render(target, i)] * length) for i, c in enumerate(CAMERAS)}
    calib = {c: CameraCalibration(c, intrinsics_from_fovy(50, SIZE[1], SIZE[0]),
                                  look_at([0.0, 0.8 if i == 0 else -0.8, 0.7], [0.6, 0.0, 0.1]),
                                  SIZE[1], SIZE[0]) for i, c in enumerate(CAMERAS)}
    return Episode(task, f"{task} the target", 15, frames, actions, state, calib, success,
                   {"k": k, **(metadata or {})})


def make_dataset(root: Path, episodes: int = 4, *, extra: bool = True, task: str = "reach",
                 metadata: dict | None = None) -> Path:
    """``episodes`` successful ``task`` episodes, plus (with ``extra``) a failed one and another task's."""
    ds = EpisodeDataset.create(root, 15, dict.fromkeys(CAMERAS, SIZE))
    for k in range(episodes):
        ds.append(make_episode(k, task=task, metadata=metadata))
    if extra:
        ds.append(make_episode(100, success=False))
        ds.append(make_episode(101, task="other"))
    return root


def tiny_config(encoder: str = "cnn", task: str = "reach"):
    """A policy small enough to train for a few steps in a test."""
    from tether.learn.config import DataConfig, EncoderConfig, PolicyConfig, UNetConfig

    return PolicyConfig(task, DataConfig(cameras=CAMERAS, image_size=SIZE),
                        EncoderConfig(name=encoder, channels=(8, 16), keypoints=8, features=16),
                        UNetConfig(down_dims=(16, 32), step_embed_dim=16))


def tiny_train(steps: int = 20, **kw):
    from tether.learn.config import TrainConfig

    return TrainConfig(**{"steps": steps, "batch_size": 16, "warmup_steps": 5, "checkpoint_every": 10,
                          "threads": 1, "lr": 3e-3, **kw})
