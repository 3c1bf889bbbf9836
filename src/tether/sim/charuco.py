"""The simulated ChArUco board, and the simulator in the role a person plays when calibrating.

:class:`SimBoard` is a :class:`tether.calibration.procedure.BoardHandler`: it holds the board in
front of a camera at a new tilt for each intrinsics view, lays it at a known pose on the table
(clearing the objects off first), or checks that the scene's board is in the gripper. To aim at a
camera it reads where the camera truly is, as a person sees where it stands; the calibration it
serves only ever sees the rendered images and the arm's own pose reports.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from tether.calibration.board import CharucoSpec
from tether.errors import SimError
from tether.geometry import invert_pose
from tether.rotations import axis_angle_quat, euler_quat, matrix_to_quat, quat_multiply, quat_to_matrix
from tether.sim.config import CharucoConfig
from tether.sim.scene import CHARUCO_BODY, plate_from_board
from tether.sim.world import SimWorld

FloatArray = NDArray[np.float64]
PARKED = (-0.6, 1.4)  # x, y (m) on the floor, out of every camera's view: where the objects go


def spec_of(c: CharucoConfig) -> CharucoSpec:
    return CharucoSpec(tuple(c.squares), c.square_length, c.marker_length, c.dictionary)  # type: ignore[arg-type]


def config_of(spec: CharucoSpec, **kw: object) -> CharucoConfig:
    """The scene's ``[charuco]`` table for a board spec (``position``, ``rpy``, ``mount`` in kw)."""
    return CharucoConfig(tuple(spec.squares), spec.square_length, spec.marker_length,  # type: ignore[arg-type]
                         spec.dictionary, **kw)  # type: ignore[arg-type]


def configured_pose(c: CharucoConfig) -> FloatArray:
    """The board frame's configured pose (world frame on the table, TCP frame in the gripper)."""
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(euler_quat("xyz", np.radians(c.rpy)))
    T[:3, 3] = c.position
    return T


def _board(world: SimWorld, mount: str) -> CharucoConfig:
    c = world.config.charuco
    if c is None:
        raise SimError("this scene has no ChArUco board: add a [charuco] table to the scene config")
    if c.mount != mount:
        raise SimError(f"the scene's ChArUco board is mounted on the {c.mount}; this step needs it on "
                       f"the {mount} (charuco.mount = {mount!r})")
    return c


def place_board(world: SimWorld, world_from_board: FloatArray) -> None:
    """Put the (table-mounted) board frame at ``world_from_board`` (4x4) and update the scene."""
    c = _board(world, "table")
    w, h = spec_of(c).size
    mid = int(world.model.body(CHARUCO_BODY).mocapid[0])
    T = np.asarray(world_from_board, float) @ invert_pose(plate_from_board(w, h))
    world.data.mocap_pos[mid] = T[:3, 3]
    world.data.mocap_quat[mid] = matrix_to_quat(T[:3, :3])
    mujoco.mj_forward(world.model, world.data)


def facing(world_from_camera: FloatArray, spec: CharucoSpec, distance: float, tilt_deg: tuple[float, float],
           rng: np.random.Generator, offset: float = 0.08, turn_deg: float = 20.0) -> FloatArray:
    """A board pose ``distance`` in front of a camera, facing it, its centre up to ``offset`` off
    the optical axis, tilted by an angle in ``tilt_deg`` about a random axis in its plane and
    turned up to ``turn_deg`` about its normal. Strong tilts are what pins the focal length down
    (OpenCV's calibration guides ask for up to ~45 degrees); a board square to the camera does not."""
    c = np.asarray(world_from_camera, float)
    centre = c[:3, 3] + c[:3, 2] * distance + c[:3, :2] @ rng.uniform(-offset, offset, 2)
    phi = rng.uniform(0, 2 * np.pi)
    tilt = axis_angle_quat([np.cos(phi), np.sin(phi), 0.0], np.radians(rng.uniform(*tilt_deg)))
    turn = euler_quat("xyz", [0.0, 0.0, np.radians(rng.uniform(-turn_deg, turn_deg))])
    R = c[:3, :3] @ quat_to_matrix(quat_multiply(tilt, turn))  # board z along the view ray, then tilted
    w, h = spec.size
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = centre - R @ np.array([w / 2, h / 2, 0.0])
    return T


class SimBoard:
    """The simulator moving the board where each calibration view needs it."""

    def __init__(self, world: SimWorld, *, seed: int = 0, distance: tuple[float, float] = (0.5, 0.9),
                 tilt_deg: tuple[float, float] = (20.0, 45.0)) -> None:
        self.world = world
        self.rng = np.random.default_rng(seed)
        self.distance = distance
        self.tilt_deg = tilt_deg
        self.shown: list[FloatArray] = []  # where the board was put (for checks)

    def _clear_table(self) -> None:
        w = self.world
        for i, name in enumerate(w.object_names):
            w.set_object_pose(name, (PARKED[0], PARKED[1] + 0.3 * i, -0.7))
        mujoco.mj_forward(w.model, w.data)

    def show(self, camera: str, view: int, views: int) -> None:
        c = _board(self.world, "table")
        T = facing(self.world.calibration(camera).world_from_camera, spec_of(c),
                   float(self.rng.uniform(*self.distance)), self.tilt_deg, self.rng)
        place_board(self.world, T)
        self.shown.append(T)

    def place(self, world_from_board: FloatArray, placement: int, placements: int) -> None:
        if placement == 0:
            self._clear_table()
        place_board(self.world, world_from_board)
        self.shown.append(np.asarray(world_from_board, float))

    def hold_in_gripper(self) -> None:
        _board(self.world, "gripper")  # built into the hand by the scene
