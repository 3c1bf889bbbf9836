"""Is the demo's drop-off spot still free? A vision-only check on static placements.

Warping keeps a placement on a fixed surface (table, shelf) where the demo put it: the keypoint of
that waypoint lies on background, which does not move. If another object now stands
there, the warped plan sets the carried object down on top of it. The demo itself shows where
the object ends up: where its last frame differs from its first, near the release waypoint.
If those pixels now differ from the demo's first frame in *every* view, something new occupies
the spot, and the demo is rejected (the policy falls back to the next one).

Needs the demo's first and last frames of each static camera; nothing from the simulator.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tether.change import ChangeConfig, changed
from tether.geometry import CameraCalibration, project

BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class DropoffConfig:
    # on for tasks that put the object on a fixed surface (see PolicyConfig.for_scene); a
    # drop-off into a container moves with it, and there the demo's pixels say nothing
    enabled: bool = False
    window_m: float = 0.15  # radius around the release waypoint where the placed object shows
    occupied_fraction: float = 0.15  # share of the placed object's pixels changed since, in every view
    min_pixels: int = 50  # fewer placed-object pixels than this in a view: that view abstains
    change: ChangeConfig = field(default_factory=lambda: ChangeConfig(floor=12.0))  # see tether.change


def _toggles(actions: NDArray[np.float64], waypoint_idx: NDArray[np.int64], closes: bool) -> list[int]:
    """Positions in ``waypoint_idx`` where the gripper closes (``closes``) or opens there."""
    shut = actions[:, 7] >= 0.5
    return [t for t, i in enumerate(waypoint_idx) if 0 < i < len(shut) and shut[i - 1] != closes == shut[i]]


def release_waypoints(actions: NDArray[np.float64], waypoint_idx: NDArray[np.int64]) -> list[int]:
    """Positions in ``waypoint_idx`` where the gripper opens (closed before, open from there)."""
    return _toggles(actions, waypoint_idx, closes=False)


def setdown_waypoint(actions: NDArray[np.float64], waypoint_idx: NDArray[np.int64]) -> int | None:
    """Position in ``waypoint_idx`` of the set-down: the last release (a re-grasp's first release,
    or an opening before any grasp, is not where the object ends up); None without a release."""
    rel = release_waypoints(actions, waypoint_idx)
    return max(rel) if rel else None


def grasp_waypoints(actions: NDArray[np.float64], waypoint_idx: NDArray[np.int64]) -> list[int]:
    """Positions in ``waypoint_idx`` where the gripper closes (open before, closed from there)."""
    return _toggles(actions, waypoint_idx, closes=True)


def disc(shape: tuple[int, int], center: NDArray[np.float64], radius: float) -> BoolArray:
    h, w = shape
    v, u = np.ogrid[:h, :w]
    return (u - center[0]) ** 2 + (v - center[1]) ** 2 <= radius**2


def occupancy(first: NDArray[np.uint8], last: NDArray[np.uint8], now: NDArray[np.uint8],
              center_px: NDArray[np.float64], radius_px: float, cfg: DropoffConfig) -> float | None:
    """Share of the placed object's pixels (demo last vs first frame, near ``center_px``) that
    differ now from the demo's first frame; None when the demo shows too little there."""
    region = changed(first, last, cfg.change) & disc(first.shape[:2], center_px, radius_px)
    if region.sum() < cfg.min_pixels:
        return None
    return float(changed(first, now, cfg.change)[region].mean())


def check_dropoffs(
    waypoints: NDArray[np.float64],
    release: list[int],
    first: Mapping[str, NDArray[np.uint8]],
    last: Mapping[str, NDArray[np.uint8]],
    now: Mapping[str, NDArray[np.uint8]],
    calibration: Mapping[str, CameraCalibration],
    cfg: DropoffConfig,
) -> str | None:
    """A reason when a static drop-off is occupied in every view that can tell, else None."""
    for t in release:
        shares: dict[str, float] = {}
        for cam, calib in calibration.items():
            uv, depth = project(calib, waypoints[t][None])
            if depth[0] <= 0:
                continue
            radius = float(calib.K[0, 0]) * cfg.window_m / float(depth[0])
            share = occupancy(first[cam], last[cam], now[cam], uv[0], radius, cfg)
            if share is not None:
                shares[cam] = share
        if shares and min(shares.values()) > cfg.occupied_fraction:
            seen = ", ".join(f"{c} {s:.0%}" for c, s in shares.items())
            return f"drop-off at waypoint {t} is occupied (changed since the demo: {seen})"
    return None


def shift_dropoff(targets: NDArray[np.float64], setdown: int | None, place_at: NDArray[np.float64]
                  ) -> NDArray[np.float64]:
    """Target waypoints with the drop-off moved to ``place_at`` (x, y) on the same surface.

    Every waypoint from the set-down (see :func:`setdown_waypoint`) on moves by the same horizontal
    offset, so the release and the retreat keep their shape and height; warping then blends the
    carry from the grasp (not moved) to the new spot. Without a set-down the targets are returned
    unchanged.
    """
    out = np.array(targets, float, copy=True)
    if setdown is None:
        return out
    xy = np.asarray(place_at, float).ravel()
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise ValueError(f"place_at must be a finite (x, y), got {place_at!r}")
    out[setdown:, :2] += xy - out[setdown, :2]
    return out
