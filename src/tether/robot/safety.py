"""Robot-side checks a plan must pass before the arm moves, and the joint guard while it moves.

The method's own checks (``tether.safety``) judge a warped plan in the abstract; these judge it
against this cell: its workspace, its speed limits, where the arm is now and how close the joints
would come to their limits. Each rejection is a sentence naming the step and the limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tether.robot.config import SpeedLimits
from tether.rotations import to_rotation
from tether.world import Workspace, check_actions

FloatArray = NDArray[np.float64]


def plan_speed_problem(actions: FloatArray, hz: float, limits: SpeedLimits) -> str | None:
    """Why consecutive actions move the TCP too fast (linear or angular), or None."""
    if len(actions) < 2:
        return None
    lin = np.linalg.norm(np.diff(actions[:, :3], axis=0), axis=1) * hz
    k = int(np.argmax(lin))
    if lin[k] > limits.max_speed:
        return f"plan step {k} moves the TCP at {lin[k]:.2f} m/s (limit {limits.max_speed:.2f} m/s)"
    rots = to_rotation(actions[:, 3:7])
    ang = (rots[:-1].inv() * rots[1:]).magnitude() * hz
    k = int(np.argmax(ang))
    if ang[k] > limits.max_rotation_speed:
        return (
            f"plan step {k} turns the TCP at {ang[k]:.2f} rad/s (limit {limits.max_rotation_speed:.2f} rad/s)"
        )
    return None


def start_problem(actions: FloatArray, tcp_position: FloatArray, limits: SpeedLimits) -> str | None:
    """Why the plan's first pose is too far from where the arm is (it would lunge), or None."""
    d = float(np.linalg.norm(actions[0, :3] - tcp_position))
    if d > limits.max_start_distance:
        return (
            f"the plan starts {d:.3f} m from the arm's TCP (limit {limits.max_start_distance:.3f} m); "
            f"move the arm there first (go_home, or a plan that begins where the arm is)"
        )
    return None


def check_plan(
    actions: object, workspace: Workspace, hz: float, limits: SpeedLimits, tcp_position: FloatArray
) -> tuple[FloatArray, str | None]:
    """The actions as an array and the first reason to refuse them (None if they may run).

    Shape, NaN and workspace problems raise :class:`~tether.world.WorldError` (from
    :func:`~tether.world.check_actions`); speed and start problems come back as a reason.
    """
    a = check_actions(actions, workspace)
    return a, plan_speed_problem(a, hz, limits) or start_problem(a, tcp_position, limits)


@dataclass(frozen=True)
class JointGuard:
    """Joint limits less a margin: planned joints must stay inside the margin, measured joints
    inside half of it (the arm's tracking may eat the rest) or the motion is stopped."""

    limits: FloatArray  # (7, 2) rad
    margin: float

    def problem(self, q: FloatArray, *, measured: bool = False, what: str = "") -> str | None:
        m = self.margin / 2 if measured else self.margin
        lo, hi = self.limits[:, 0] + m, self.limits[:, 1] - m
        bad = np.flatnonzero((q < lo) | (q > hi))
        if not bad.size:
            return None
        j = int(bad[0])
        side = "lower" if q[j] < lo[j] else "upper"
        bound = self.limits[j, 0] if side == "lower" else self.limits[j, 1]
        return (
            f"{what}joint {j + 1} at {q[j]:.3f} rad comes within {m:.3f} rad of its {side} limit "
            f"{bound:.3f} rad"
        )
