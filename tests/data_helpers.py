"""Synthetic episodes and comparisons shared by the tether.data tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tether.episode import ACTION_NAMES, STATE_NAMES, Episode
from tether.geometry import CameraCalibration, intrinsics_from_fovy, look_at

FPS = 10
CAMERAS = {"front": (60, 80), "wrist": (48, 64)}  # (height, width)
FRAME_TOLERANCE = 3.0  # mean absolute error in 0..255 allowed by lossy H.264
TESTS_DIR = Path(__file__).resolve().parent
SRC_DIR = TESTS_DIR.parent / "src"


def make_frames(seed: int, n: int, h: int, w: int) -> np.ndarray:
    """Smooth moving colour gradients: realistic for H.264, different per seed and frame."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    frames = np.empty((n, h, w, 3), np.uint8)
    for t in range(n):
        r = 128 + 80 * np.sin(xx / w * 3.0 + 0.25 * t + seed)
        g = 128 + 80 * np.cos(yy / h * 3.0 - 0.15 * t + 0.5 * seed)
        b = 128 + 60 * np.sin((xx + yy) / (w + h) * 4.0 + 0.1 * t)
        frames[t] = np.stack([r, g, b], axis=-1).clip(0, 255).astype(np.uint8)
    return frames


def make_episode(seed: int, task: str | None = None, n: int | None = None) -> Episode:
    """A deterministic synthetic episode; ``seed`` decides everything not given."""
    rng = np.random.default_rng(seed)
    n = n if n is not None else 10 + 2 * (seed % 4)
    frames = {cam: make_frames(seed, n, h, w) for cam, (h, w) in CAMERAS.items()}
    calibration = {
        cam: CameraCalibration(
            name=cam,
            K=intrinsics_from_fovy(50.0 + seed % 20, w, h),
            world_from_camera=look_at([1.0 + 0.1 * seed, -0.3, 0.8], [0.0, 0.1, 0.0]),
            width=w,
            height=h,
        )
        for cam, (h, w) in CAMERAS.items()
    }
    actions = rng.normal(size=(n, len(ACTION_NAMES)))
    actions[:, 7] = (np.arange(n) > n // 2).astype(float)
    return Episode(
        task=task if task is not None else f"task-{seed % 3}",
        instruction=f"please do thing {seed}",
        fps=FPS,
        frames=frames,
        actions=actions,
        state=rng.normal(size=(n, len(STATE_NAMES))),
        calibration=calibration,
        success=seed % 2 == 0,
        metadata={
            "seed": np.int64(seed),
            "score": np.float32(0.5),
            "ids": np.arange(3),
            "ok": True,
        },
    )


def assert_same_episode(got: Episode, want: Episode, frames: bool = True) -> None:
    assert got.task == want.task
    assert got.instruction == want.instruction
    assert got.success == want.success
    assert got.fps == want.fps
    assert got.actions.dtype == np.float64 and got.state.dtype == np.float64
    np.testing.assert_allclose(got.actions, want.actions, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(got.state, want.state, rtol=1e-6, atol=1e-6)
    assert got.metadata == json.loads(json.dumps(want.metadata, default=lambda o: o.tolist()))
    assert set(got.calibration) == set(want.calibration)
    for cam, cal in want.calibration.items():
        np.testing.assert_array_equal(got.calibration[cam].K, cal.K)
        np.testing.assert_array_equal(got.calibration[cam].world_from_camera, cal.world_from_camera)
        assert (got.calibration[cam].width, got.calibration[cam].height) == (cal.width, cal.height)
    if frames:
        assert set(got.frames) == set(want.frames)
        for cam, fr in want.frames.items():
            assert got.frames[cam].shape == fr.shape and got.frames[cam].dtype == np.uint8
            err = np.abs(got.frames[cam].astype(np.int16) - fr.astype(np.int16)).mean()
            assert err < FRAME_TOLERANCE, f"{cam}: mean abs error {err:.2f}"


def want_no_meta(seed: int) -> Episode:
    ep = make_episode(seed)
    ep.metadata = {}
    return ep
