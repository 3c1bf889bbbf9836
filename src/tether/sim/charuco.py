"""The simulated ChArUco board: where it is, and moving it (a mocap body, so no physics step).

Used to calibrate the simulated cameras the way a real cell is calibrated (``tether calibrate``),
and to test that calibration against the simulator's true cameras.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from tether.errors import SimError
from tether.geometry import invert_pose
from tether.robot.charuco import CharucoSpec
from tether.rotations import euler_quat, matrix_to_quat, quat_to_matrix
from tether.sim.config import CharucoConfig
from tether.sim.scene import CHARUCO_BODY, CHARUCO_THICKNESS
from tether.sim.world import SimWorld

FloatArray = NDArray[np.float64]


def spec_of(c: CharucoConfig) -> CharucoSpec:
    return CharucoSpec(tuple(c.squares), c.square_length, c.marker_length, c.dictionary)  # type: ignore[arg-type]


def geom_from_board(spec: CharucoSpec) -> FloatArray:
    """The board frame in the plate's frame: the top face's (-x, +y) corner, x along +x, y along
    -y, z down into the plate (how MuJoCo lays a 2-D texture on a box's top face)."""
    w, h = spec.size
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[:3, 3] = (-w / 2, h / 2, CHARUCO_THICKNESS / 2)
    return T


def configured_pose(c: CharucoConfig) -> FloatArray:
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(euler_quat("xyz", np.radians(c.rpy)))
    T[:3, 3] = c.position
    return T


def place_board(world: SimWorld, world_from_board: FloatArray) -> None:
    """Put the board frame at ``world_from_board`` (4x4) and update the scene."""
    c = world.config.charuco
    if c is None:
        raise SimError("this scene has no ChArUco board: add a [charuco] table to the scene config")
    mid = int(world.model.body(CHARUCO_BODY).mocapid[0])
    T = np.asarray(world_from_board, float) @ invert_pose(geom_from_board(spec_of(c)))
    world.data.mocap_pos[mid] = T[:3, 3]
    world.data.mocap_quat[mid] = matrix_to_quat(T[:3, :3])
    mujoco.mj_forward(world.model, world.data)


def board_corners_world(world: SimWorld, world_from_board: FloatArray) -> FloatArray:
    """The board's ChArUco corners in world coordinates (for checks)."""
    c = world.config.charuco
    if c is None:
        raise SimError("this scene has no ChArUco board")
    pts = np.asarray(spec_of(c).board().getChessboardCorners(), float)
    return pts @ world_from_board[:3, :3].T + world_from_board[:3, 3]
