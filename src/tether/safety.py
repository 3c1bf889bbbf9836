"""Checks a plan must pass before it reaches the robot. Each rejection carries its reason."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tether.geometry import CameraCalibration, pixel_rays, point_to_ray_distance


@dataclass(frozen=True)
class SafetyLimits:
    workspace_min: tuple[float, float, float] = (0.2, -0.6, -0.1)
    workspace_max: tuple[float, float, float] = (1.0, 0.6, 1.0)
    max_ray_gap: float = 0.10  # m: two-view rays further apart than this do not meet
    max_speed: float = 0.8  # m/s of the TCP between consecutive plan steps
    cross_view_tolerance: float = 0.10  # m
    cross_view_pixels: float = 10.0  # px


def check_ray_gaps(gaps: NDArray[np.float64], limits: SafetyLimits) -> str | None:
    bad = np.flatnonzero(gaps > limits.max_ray_gap)
    if bad.size:
        k = int(bad[0])
        return (f"waypoint {k}: the two views' rays miss each other by {gaps[k]:.3f} m "
                f"(> {limits.max_ray_gap:.2f} m)")
    return None


def check_workspace(points: NDArray[np.float64], limits: SafetyLimits, what: str = "plan") -> str | None:
    lo, hi = np.asarray(limits.workspace_min), np.asarray(limits.workspace_max)
    out = np.flatnonzero(np.any((points < lo) | (points > hi), axis=1))
    if out.size:
        k = int(out[0])
        return f"{what} point {k} at {np.round(points[k], 3).tolist()} is outside the workspace"
    return None


def check_speed(positions: NDArray[np.float64], hz: float, limits: SafetyLimits) -> str | None:
    if len(positions) < 2:
        return None
    speed = np.linalg.norm(np.diff(positions, axis=0), axis=1) * hz
    k = int(np.argmax(speed))
    if speed[k] > limits.max_speed:
        return f"plan step {k} moves at {speed[k]:.2f} m/s (> {limits.max_speed:.2f} m/s)"
    return None


def cross_view_distance(
    waypoints: NDArray[np.float64], other_pixels: NDArray[np.float64], other: CameraCalibration
) -> NDArray[np.float64]:
    """Distance from each 3-D waypoint to the ray of its match in the other view."""
    o, d = pixel_rays(other, other_pixels)
    return point_to_ray_distance(waypoints, o, d)


def check_cross_view(
    demo_distance: NDArray[np.float64],
    scene_distance: NDArray[np.float64],
    scene_match_offset: NDArray[np.float64],
    limits: SafetyLimits,
) -> str | None:
    """Reject when a keypoint's cross-view consistency changed a lot between demo and scene.

    ``scene_match_offset`` is how much further (px) the cross-view match lands from the other
    view's keypoint in the scene than in the demo: a keypoint inside an object is seen on
    different surface points from the two cameras, so only a change of that offset is suspect.

    A wrong correspondence can triangulate by coincidence; matching the keypoint into the other
    view of the same scene exposes it: its ray then passes far from the triangulated waypoint.
    """
    diff = np.abs(scene_distance - demo_distance)
    far = scene_match_offset > limits.cross_view_pixels
    bad = np.flatnonzero((diff > limits.cross_view_tolerance) | far)
    if bad.size:
        k = int(bad[0])
        return (f"waypoint {k}: cross-view check failed (ray distance changed by {diff[k]:.3f} m, "
                f"match {scene_match_offset[k]:.1f} px further off than in the demo)")
    return None
