"""ChArUco calibration on boards rendered in the simulated world, against its true cameras.

Intrinsics from a tilted board at several poses in front of each camera; extrinsics from the board
lying at three known poses on the table, and by hand-eye from the board held by the gripper at
eight arm poses. Targets: focal length within 0.5 %, camera pose within 3 mm and 0.3 degrees.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tether.robot.charuco import (
    calibrate_intrinsics,
    detect,
    extrinsics_from_known_boards,
    hand_eye,
    pose_error,
)
from tether.rotations import euler_quat, quat_to_matrix
from tether.sim.config import CharucoConfig, load_config

BOARD = CharucoConfig(squares=(6, 4), square_length=0.07, marker_length=0.052, dictionary="DICT_4X4_50")


def _pose(position, rpy_deg) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(euler_quat("xyz", np.radians(rpy_deg)))
    T[:3, 3] = position
    return T


@pytest.fixture(scope="module")
def world():
    from tether.sim.world import SimWorld

    cfg = replace(load_config(), charuco=BOARD)
    with SimWorld(cfg, cameras=["left", "right"]) as w:
        yield w


def _facing(cam, distance, tilt, rng, spec) -> np.ndarray:
    """A board pose ``distance`` in front of the camera, facing it, tilted by up to ``tilt`` deg."""
    from tether.geometry import look_at

    c = cam.world_from_camera
    centre = c[:3, 3] + c[:3, 2] * distance + c[:3, :2] @ rng.uniform(-0.08, 0.08, 2)
    # board z into the board = along the view ray; tilt about its own x and y
    R = c[:3, :3] @ quat_to_matrix(euler_quat("xyz", np.radians(rng.uniform(-tilt, tilt, 3) * [1, 1, 0.5])))
    w, h = spec.size
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = centre - R @ np.array([w / 2, h / 2, 0.0])
    assert look_at is not None
    return T


@pytest.fixture(scope="module")
def intrinsics(world):
    from tether.sim.charuco import place_board, spec_of

    spec = spec_of(BOARD)
    rng = np.random.default_rng(0)
    out = {}
    for cam in ("left", "right"):
        truth = world.calibration(cam)
        dets = []
        for _ in range(12):
            place_board(world, _facing(truth, rng.uniform(0.55, 0.85), 35, rng, spec))
            d = detect(world.render([cam])[cam], spec)
            if d is not None:
                dets.append(d)
        out[cam] = (calibrate_intrinsics(dets, distortion=False), truth, len(dets))
    return out


def test_intrinsics_focal_length_within_half_a_percent(intrinsics):
    for cam, (res, truth, n) in intrinsics.items():
        assert n >= 8, f"{cam}: board found in only {n} views"
        f_err = np.abs(np.diag(res.K)[:2] / np.diag(truth.K)[:2] - 1)
        c_err = np.abs(res.K[:2, 2] - truth.K[:2, 2])
        print(
            f"\n{cam}: fx {res.K[0, 0]:.2f} fy {res.K[1, 1]:.2f} (true {truth.K[0, 0]:.2f}), "
            f"focal error {100 * f_err.max():.3f} %, principal point off by {c_err.max():.2f} px, "
            f"reprojection RMS {res.rms:.3f} px over {res.views} views"
        )
        assert f_err.max() < 0.005
        assert c_err.max() < 3.0
        assert res.rms < 0.5


def test_extrinsics_from_a_board_at_known_poses_on_the_table(world, intrinsics):
    from tether.sim.charuco import configured_pose, place_board, spec_of

    spec = spec_of(BOARD)
    for name in world.object_names:  # clear the table
        world.set_object_pose(name, (-0.5, 1.0 + world.object_names.index(name) * 0.3, 0.0))
    base = configured_pose(replace(BOARD, position=(0.26, 0.22, 0.001)))
    placements = [
        base,
        base @ _pose((0.04, 0.10, 0), (0, 0, 15)),
        base @ _pose((-0.02, -0.08, 0), (0, 0, -12)),
        base @ _pose((0.10, 0.02, 0), (0, 0, 8)),
    ]
    for cam in ("left", "right"):
        res, truth, _ = intrinsics[cam]
        dets, poses = [], []
        for T in placements:
            place_board(world, T)
            d = detect(world.render([cam])[cam], spec)
            if d is not None:
                dets.append(d)
                poses.append(T)
        assert len(dets) >= 2, f"{cam}: the board on the table was found {len(dets)} times"
        ext = extrinsics_from_known_boards(dets, poses, res.K)
        dt, dr = pose_error(ext.world_from_camera, truth.world_from_camera)
        print(
            f"\n{cam} (known board): {1000 * dt:.2f} mm, {dr:.3f} deg, reprojection RMS {ext.rms:.3f} px, "
            f"{ext.corners} corners"
        )
        assert dt < 0.003 and dr < 0.3


def test_hand_eye_with_the_board_in_the_gripper(world, intrinsics):
    from tether.sim.charuco import place_board, spec_of

    spec = spec_of(BOARD)
    w, h = spec.size
    gripper_from_board = np.eye(4)  # board face up under the fingers, its z along the TCP's
    gripper_from_board[:3, 3] = (-w / 2, -h / 2, 0.03)
    rng = np.random.default_rng(1)
    tcp_poses, joints = [], []
    for _ in range(16):
        pos = np.array([0.45, 0.0, 0.28]) + rng.uniform([-0.08, -0.1, -0.06], [0.08, 0.1, 0.06])
        quat = euler_quat(
            "xyz", np.radians([180 + rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-40, 40)])
        )
        q = world.ik.solve(pos, quat)
        joints.append(q)
        world.reset_robot(q)
        p, qt = world.tcp_pose()
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = quat_to_matrix(qt), p
        tcp_poses.append(T)
    for cam in ("left", "right"):
        res, truth, _ = intrinsics[cam]
        dets, used = [], []
        for T, q in zip(tcp_poses, joints, strict=True):
            world.reset_robot(q)
            place_board(world, T @ gripper_from_board)
            d = detect(world.render([cam])[cam], spec)
            if d is not None:
                dets.append(d)
                used.append(T)
        he = hand_eye(dets, used, res.K)
        dt, dr = pose_error(he.world_from_camera, truth.world_from_camera)
        bt, br = pose_error(he.board_in_gripper, gripper_from_board)
        print(
            f"\n{cam} (hand-eye, {len(dets)} views): {1000 * dt:.2f} mm, {dr:.3f} deg, board in gripper "
            f"{1000 * bt:.2f} mm, {br:.3f} deg, reprojection RMS {he.rms:.3f} px"
        )
        assert dt < 0.003 and dr < 0.3
