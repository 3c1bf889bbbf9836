"""Differential inverse kinematics for the Panda's tool centre point, with mink.

The solver runs on a robot-only model (no scene, no fingers) and is warm-started from its own
previous solution, not from the measured joints: the servos' tiny tracking error then cannot
feed back into the target, and a constant target gives a constant joint command.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from numpy.typing import NDArray

from tether.sim import robot


class TcpIK:
    """Maps TCP pose targets (position, wxyz quaternion) to arm joint targets."""

    def __init__(self, iterations: int = 12, tol_pos: float = 2e-4, tol_rot: float = 2e-3) -> None:
        self.model = mujoco.MjModel.from_xml_string(robot.robot_only_xml())
        self.config = mink.Configuration(self.model)
        self.frame = mink.FrameTask(
            frame_name=robot.TCP_SITE,
            frame_type="site",
            position_cost=1.0,
            orientation_cost=0.6,
            lm_damping=1e-3,
        )
        self.posture = mink.PostureTask(self.model, cost=2e-3)
        self.limits = [mink.ConfigurationLimit(self.model)]
        self.iterations = iterations
        self.tol_pos = tol_pos
        self.tol_rot = tol_rot
        self.reset(robot.HOME_QPOS)

    def reset(self, q: NDArray[np.float64]) -> None:
        self.config.update(np.asarray(q, float).copy())
        self.posture.set_target(robot.HOME_QPOS.copy())

    @property
    def q(self) -> NDArray[np.float64]:
        return self.config.q.copy()

    def tcp_pose(self, q: NDArray[np.float64] | None = None) -> tuple[NDArray, NDArray]:
        """Forward kinematics of the TCP (position, wxyz quaternion) at ``q`` or the current q."""
        if q is not None:
            self.config.update(np.asarray(q, float))
        T = self.config.get_transform_frame_to_world(robot.TCP_SITE, "site")
        return T.translation().copy(), T.rotation().wxyz.copy()

    def solve(self, pos: NDArray[np.float64], quat_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
        """Joint targets reaching the pose as closely as the limits allow."""
        target = mink.SE3.from_rotation_and_translation(
            mink.SO3(np.asarray(quat_wxyz, float) / np.linalg.norm(quat_wxyz)),
            np.asarray(pos, float),
        )
        self.frame.set_target(target)
        dt = 0.1
        for _ in range(self.iterations):
            err = self.frame.compute_error(self.config)
            if np.linalg.norm(err[:3]) < self.tol_pos and np.linalg.norm(err[3:]) < self.tol_rot:
                break
            vel = mink.solve_ik(
                self.config, [self.frame, self.posture], dt, solver="daqp", damping=1e-4,
                limits=self.limits,
            )
            self.config.integrate_inplace(vel, dt)
        return self.config.q.copy()
