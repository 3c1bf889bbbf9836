"""World actions and robot state as the vectors the model predicts and conditions on.

Orientations become the first two columns of their rotation matrix (the continuous 6-D
representation): quaternions have two signs for one turn, which a regression target must not.
Model actions are (x, y, z, r1..r6, gripper); proprioception is (tcp x, y, z, r1..r6, finger
width), read from an episode's state row or :meth:`tether.world.RobotState.vector`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tether.episode import ACTION_DIM, STATE_DIM, STATE_TCP, STATE_TCP_QUAT, STATE_WIDTH
from tether.learn.errors import LearnError
from tether.rotations import matrix_to_quat, quat_to_matrix

MODEL_ACTION_DIM = 10
PROPRIO_DIM = 10
# the least range each proprioception entry is normalised over (tcp xyz m, the 6-D rotation's
# entries, finger width m): a top-down gripper's tilt entries barely move in training (~0.015),
# and a 1 degree tilt at run time must not read as a value far outside anything seen
PROPRIO_MIN_SPAN = np.array([0.02] * 3 + [0.2] * 6 + [0.04])

FloatArray = NDArray[np.float64]


def quat_to_6d(quat_wxyz: ArrayLike) -> FloatArray:
    """(N, 4) w-x-y-z quaternions -> (N, 6): the rotation matrix's first two columns."""
    R = quat_to_matrix(np.atleast_2d(np.asarray(quat_wxyz, float)))
    return np.concatenate([R[:, :, 0], R[:, :, 1]], axis=1)


def sixd_to_quat(r6: ArrayLike) -> FloatArray:
    """(N, 6) -> (N, 4) w-x-y-z, orthonormalising the two columns (Gram-Schmidt) first."""
    r = np.atleast_2d(np.asarray(r6, float))
    a, b = r[:, :3], r[:, 3:]
    x = a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-9)
    b = b - np.sum(x * b, axis=1, keepdims=True) * x
    y = b / np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-9)
    z = np.cross(x, y)
    return matrix_to_quat(np.stack([x, y, z], axis=2))


def actions_to_model(actions: ArrayLike) -> FloatArray:
    a = np.asarray(actions, float)
    if a.ndim != 2 or a.shape[1] != ACTION_DIM:
        raise LearnError(f"actions must be (N, {ACTION_DIM}) (xyz, wxyz, gripper), got {a.shape}")
    return np.concatenate([a[:, :3], quat_to_6d(a[:, 3:7]), (a[:, 7:8] >= 0.5).astype(float)], axis=1)


def model_to_actions(m: ArrayLike) -> FloatArray:
    """Model vectors back to world actions; the gripper is thresholded to 0 or 1."""
    v = np.asarray(m, float)
    if v.ndim != 2 or v.shape[1] != MODEL_ACTION_DIM:
        raise LearnError(f"model actions must be (N, {MODEL_ACTION_DIM}), got {v.shape}")
    return np.concatenate([v[:, :3], sixd_to_quat(v[:, 3:9]), (v[:, 9:10] >= 0.5).astype(float)], axis=1)


def state_to_proprio(state: ArrayLike) -> FloatArray:
    s = np.atleast_2d(np.asarray(state, float))
    if s.shape[1] != STATE_DIM:
        raise LearnError(f"robot state rows must have {STATE_DIM} values, got {s.shape}")
    width = s[:, STATE_WIDTH : STATE_WIDTH + 1]
    return np.concatenate([s[:, STATE_TCP], quat_to_6d(s[:, STATE_TCP_QUAT]), width], axis=1)
