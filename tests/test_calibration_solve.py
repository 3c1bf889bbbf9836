"""The calibration solves on synthetic corners (projected through a known camera, with pixel
noise): they recover what made the pixels, and say clearly when they cannot."""

from __future__ import annotations

import numpy as np
import pytest

from tether.calibration.board import CharucoSpec, Detection
from tether.calibration.solve import (
    calibrate_intrinsics,
    extrinsics_from_known_boards,
    hand_eye,
    pose_error,
    reproject,
)
from tether.errors import CalibrationError
from tether.geometry import invert_pose, look_at
from tether.rotations import euler_quat, quat_to_matrix

SPEC = CharucoSpec((6, 4), 0.07, 0.052, "DICT_4X4_50")
K = np.array([[515.0, 0, 319.5], [0, 515.0, 239.5], [0, 0, 1]])
CORNERS = np.asarray(SPEC.board().getChessboardCorners(), float)


def pose(position, rpy_deg) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(euler_quat("xyz", np.radians(rpy_deg)))
    T[:3, 3] = position
    return T


def seen(world_from_board, world_from_camera, rng, noise=0.1) -> Detection:
    """The board's corners as a 640x480 camera sees them, with Gaussian pixel noise."""
    n = len(CORNERS)
    ids = np.arange(n, dtype=np.int32)
    pix = reproject(Detection(np.zeros((n, 2)), ids, CORNERS, 0, (640, 480)), world_from_board,
                    world_from_camera, K)
    assert np.all((pix > 0) & (pix < [640, 480])), "the synthetic board left the image"
    return Detection(pix + rng.normal(0, noise, pix.shape), ids, CORNERS, 12, (640, 480))


CAMERA = look_at(np.array([0.05, 0.8, 0.7]), np.array([0.6, 0.02, 0.1]))


def test_intrinsics_from_tilted_views():
    rng = np.random.default_rng(0)
    dets = []
    for _ in range(10):
        T = CAMERA @ pose([rng.uniform(-0.25, -0.1), rng.uniform(-0.2, -0.05), rng.uniform(0.6, 0.9)],
                          rng.uniform(-30, 30, 3))
        dets.append(seen(T, CAMERA, rng))
    res = calibrate_intrinsics(dets, distortion=False)
    assert np.abs(np.diag(res.K)[:2] / 515.0 - 1).max() < 0.003
    assert res.rms == pytest.approx(0.1, abs=0.05) and len(res.per_view_rms) == 10
    with pytest.raises(CalibrationError, match="at least 4 views"):
        calibrate_intrinsics(dets[:3])


def test_extrinsics_from_known_board_poses():
    rng = np.random.default_rng(1)
    poses = [pose([0.39 + dx, 0.19 + dy, 0.0], [180, 0, yaw]) for dx, dy, yaw in
             ((0, 0, 0), (0.06, 0.06, 12), (-0.06, -0.07, -10))]
    res = extrinsics_from_known_boards([seen(T, CAMERA, rng) for T in poses], poses, K)
    dt, dr = pose_error(res.world_from_camera, CAMERA)
    assert dt < 0.002 and dr < 0.1 and res.corners == 3 * len(CORNERS)
    with pytest.raises(CalibrationError, match="one known board pose per detection"):
        extrinsics_from_known_boards([seen(poses[0], CAMERA, rng)], poses, K)


def test_hand_eye_recovers_the_camera_and_the_board_in_the_gripper():
    rng = np.random.default_rng(2)
    gripper_from_board = pose([-0.21, -0.14, 0.10], [0, 0, 0])
    tcps, dets = [], []
    for _ in range(10):
        tcp = pose(np.array([0.45, 0.0, 0.30]) + rng.uniform(-0.06, 0.06, 3),
                   [180 + rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-40, 40)])
        tcps.append(tcp)
        dets.append(seen(tcp @ gripper_from_board, CAMERA, rng))
    res = hand_eye(dets, tcps, K)
    dt, dr = pose_error(res.world_from_camera, CAMERA)
    bt, br = pose_error(res.board_in_gripper, gripper_from_board)
    assert dt < 0.002 and dr < 0.1 and bt < 0.002 and br < 0.2
    assert np.allclose(invert_pose(invert_pose(res.world_from_camera)), res.world_from_camera)
    with pytest.raises(CalibrationError, match="at least 5 views"):
        hand_eye(dets[:4], tcps[:4], K)
