"""One recorded trajectory: camera frames, actions, robot state, calibration and task.

Row ``t`` pairs the observation taken *before* ``actions[t]`` is applied with that action, as in
LeRobot. The last row holds the final observation with a hold action (the previous action
repeated), so an episode's first and last frames show the scene before and after.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tether.errors import EpisodeError
from tether.geometry import CameraCalibration

# Action layout: TCP position (3), TCP orientation quaternion w, x, y, z (4), gripper (1: closed).
ACTION_NAMES: tuple[str, ...] = ("x", "y", "z", "qw", "qx", "qy", "qz", "gripper")
# Robot state layout: 7 joint angles, finger opening (m), TCP position (3), TCP quaternion (4).
STATE_NAMES: tuple[str, ...] = (
    *(f"joint{i}" for i in range(1, 8)),
    "finger_width",
    "tcp_x",
    "tcp_y",
    "tcp_z",
    "tcp_qw",
    "tcp_qx",
    "tcp_qy",
    "tcp_qz",
)
ACTION_DIM = len(ACTION_NAMES)
STATE_DIM = len(STATE_NAMES)
# columns of a state row, by what they hold
STATE_JOINTS = slice(STATE_NAMES.index("joint1"), STATE_NAMES.index("joint7") + 1)
STATE_WIDTH = STATE_NAMES.index("finger_width")
STATE_TCP = slice(STATE_NAMES.index("tcp_x"), STATE_NAMES.index("tcp_z") + 1)
STATE_TCP_QUAT = slice(STATE_NAMES.index("tcp_qw"), STATE_NAMES.index("tcp_qz") + 1)


@dataclass
class Episode:
    """A trajectory with everything needed to summarise, replay, warp or learn from it."""

    task: str
    instruction: str
    fps: int
    frames: dict[str, NDArray[np.uint8]]  # camera name -> (T, H, W, 3)
    actions: NDArray[np.float64]  # (T, ACTION_DIM)
    state: NDArray[np.float64]  # (T, STATE_DIM)
    calibration: dict[str, CameraCalibration]
    success: bool | None  # None: not judged (a judge failed); neither a success nor a failure
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.actions = np.asarray(self.actions, dtype=np.float64)
        self.state = np.asarray(self.state, dtype=np.float64)
        self.validate()

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    @property
    def cameras(self) -> list[str]:
        return list(self.frames)

    def frame_sizes(self) -> dict[str, tuple[int, int]]:
        """camera -> (height, width)."""
        return {cam: (int(fr.shape[1]), int(fr.shape[2])) for cam, fr in self.frames.items()}

    def validate(self) -> None:
        """Raise :class:`EpisodeError` naming the first inconsistency found."""
        if not self.task:
            raise EpisodeError("episode has an empty task name")
        if self.fps <= 0:
            raise EpisodeError(f"episode fps must be positive, got {self.fps}")
        if self.actions.ndim != 2 or self.actions.shape[1] != ACTION_DIM:
            raise EpisodeError(f"actions must be (T, {ACTION_DIM}), got {self.actions.shape}")
        n = self.actions.shape[0]
        if n < 2:
            raise EpisodeError(f"episode needs at least 2 rows, got {n}")
        if self.state.shape != (n, STATE_DIM):
            raise EpisodeError(f"state must be ({n}, {STATE_DIM}), got {self.state.shape}")
        if not np.all(np.isfinite(self.actions)):
            raise EpisodeError("actions contain NaN or inf")
        if not np.all(np.isfinite(self.state)):
            raise EpisodeError("state contains NaN or inf")
        for cam, fr in self.frames.items():
            if fr.dtype != np.uint8 or fr.ndim != 4 or fr.shape[-1] != 3:
                raise EpisodeError(f"frames[{cam!r}] must be uint8 (T, H, W, 3), got {fr.shape}")
            if fr.shape[0] != n:
                raise EpisodeError(f"frames[{cam!r}] has {fr.shape[0]} frames for {n} actions")
        for cam in self.calibration:
            if cam not in self.frames:
                raise EpisodeError(f"calibration for camera {cam!r} that has no frames")

    def first_frames(self) -> dict[str, NDArray[np.uint8]]:
        return {cam: fr[0] for cam, fr in self.frames.items()}

    def last_frames(self) -> dict[str, NDArray[np.uint8]]:
        return {cam: fr[-1] for cam, fr in self.frames.items()}
