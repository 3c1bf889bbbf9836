"""Segment-wise trajectory warping in space, and arc-length re-timing.

A demo's TCP path is split at its waypoints (the gripper toggles): start→w1, w1→w2, …, wT→end.
Each action in segment [w_t, w_t+1] moves by d = (1−α)·d_t + α·d_t+1, where d_t = w̃_t − w_t and α
is where the action's projection onto the line w_t→w_t+1 sits between the two ends. The first
segment starts with zero displacement (the robot's start pose is not moved); the segment after the
last waypoint keeps the last displacement. Orientation and gripper stay as demonstrated.

Re-timing then keeps the demo's speed: each segment's step count scales with (warped arc length /
demo arc length), and the new steps follow the demo's distribution of progress along the path.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tether import rotations

FloatArray = NDArray[np.float64]


def interpolation_alpha(points: ArrayLike, start: ArrayLike, end: ArrayLike) -> FloatArray:
    """α ∈ [0, 1] of each point along start→end, from its projection onto that line.

    α = |p − start| / (|p − start| + |p − end|) with p the projected point: 0 at the start and 1
    at the end, as in the paper's text and its reference code. It is not clamped: a point that
    projects beyond an end folds back (beyond the end, α falls from 1 towards ½ with distance;
    before the start, it rises from 0 towards ½), so it stays in [0, 1] without saturating.
    """
    x = np.atleast_2d(np.asarray(points, float))
    a, b = np.asarray(start, float), np.asarray(end, float)
    v = b - a
    vv = float(v @ v)
    if vv < 1e-18:
        return np.zeros(len(x))  # degenerate segment: both ends coincide, displacement is d_t
    p = a + np.outer((x - a) @ v / vv, v)
    da = np.linalg.norm(p - a, axis=1)
    db = np.linalg.norm(p - b, axis=1)
    return da / np.maximum(da + db, 1e-12)


def segment_bounds(n: int, waypoint_idx: ArrayLike) -> list[tuple[int, int]]:
    """Inclusive index ranges of the segments start→w1, …, wT→end (neighbours share an end)."""
    idx = [int(i) for i in np.asarray(waypoint_idx, int)]
    if any(b <= a for a, b in pairwise(idx)):
        raise ValueError(f"waypoint indices must increase strictly, got {idx}")
    if idx and (idx[0] <= 0 or idx[-1] > n - 1):
        raise ValueError(f"waypoint indices must lie in [1, {n - 1}], got {idx}")
    cuts = [0, *idx, n - 1]
    return list(pairwise(cuts))


def warp_positions(
    positions: ArrayLike, waypoint_idx: ArrayLike, targets: ArrayLike
) -> FloatArray:
    """Displace a TCP path so that its waypoints land on ``targets`` (spatial interpolation)."""
    pos = np.asarray(positions, float)
    idx = np.asarray(waypoint_idx, int)
    tgt = np.asarray(targets, float).reshape(-1, 3)
    if len(tgt) != len(idx):
        raise ValueError(f"{len(idx)} waypoints but {len(tgt)} targets")
    if not np.all(np.isfinite(tgt)):
        raise ValueError("warp targets contain NaN or inf")
    src = pos[idx]
    disp = tgt - src
    ends = np.vstack([pos[:1], src, pos[-1:]])  # segment end points in the demo
    d_ends = np.vstack([np.zeros((1, 3)), disp, disp[-1:] if len(disp) else np.zeros((1, 3))])
    out = pos.copy()
    for s, (a, b) in enumerate(segment_bounds(len(pos), idx)):
        if s == len(idx):  # after the last waypoint: keep its displacement
            out[a : b + 1] = pos[a : b + 1] + d_ends[s]
            continue
        alpha = interpolation_alpha(pos[a : b + 1], ends[s], ends[s + 1])
        out[a : b + 1] = pos[a : b + 1] + (1 - alpha)[:, None] * d_ends[s] + alpha[:, None] * d_ends[
            s + 1
        ]
    return out


def arc_length(path: ArrayLike) -> FloatArray:
    """Cumulative arc length along a polyline, starting at 0."""
    p = np.asarray(path, float)
    return np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]


def retime_segment(
    demo: FloatArray, warped: FloatArray, quats: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Resample one warped segment so it moves at the demo's speed. Ends are kept exactly."""
    n = len(demo)
    L, Lw = arc_length(demo), arc_length(warped)
    if n < 2 or L[-1] < 1e-6 or Lw[-1] < 1e-6:
        return warped, quats
    steps = max(int(round((n - 1) * Lw[-1] / L[-1])), 1)
    t_demo = np.linspace(0.0, 1.0, n)
    s_demo = L / L[-1]  # progress along the path as a function of demo time
    t_new = np.linspace(0.0, 1.0, steps + 1)
    s_new = np.interp(t_new, t_demo, s_demo) * Lw[-1]
    # position at arc length s_new along the warped polyline (monotone lookup)
    pos = np.column_stack([np.interp(s_new, Lw, warped[:, k]) for k in range(3)])
    # orientation: same fraction of demo time
    return pos, rotations.slerp_path(t_demo, quats, np.interp(t_new, t_demo, t_demo))


@dataclass(frozen=True)
class WarpResult:
    actions: FloatArray  # (M, 8) xyz, wxyz, gripper
    waypoint_idx: NDArray[np.int64]  # where the waypoints sit in the new plan


def warp_trajectory(
    actions: ArrayLike, waypoint_idx: ArrayLike, targets: ArrayLike, *, retime: bool = True
) -> WarpResult:
    """Warp a demo's actions onto new waypoints; re-time each segment to keep the demo's speed.

    Gripper commands are piecewise constant between waypoints (the waypoints are the toggles), so
    each segment takes the gripper value it had in the demo and toggles stay at the waypoints.
    """
    acts = np.asarray(actions, float)
    if acts.ndim != 2 or acts.shape[1] != 8:
        raise ValueError(f"actions must be (N, 8), got {acts.shape}")
    idx = np.asarray(waypoint_idx, int)
    warped = warp_positions(acts[:, :3], idx, targets)
    if not retime:
        out = acts.copy()
        out[:, :3] = warped
        return WarpResult(out, idx.copy())
    rows: list[FloatArray] = []
    wp: list[int] = []
    bounds = segment_bounds(len(acts), idx)
    for s, (a, b) in enumerate(bounds):
        pos, quat = retime_segment(acts[a : b + 1, :3], warped[a : b + 1], acts[a : b + 1, 3:7])
        # rows a..b-1 hold the segment's gripper value; row b (a waypoint) already the next one
        grip = np.full(len(pos), acts[a, 7])
        grip[-1] = acts[b, 7]
        seg = np.c_[pos, quat, grip]
        if s > 0:
            seg = seg[1:]  # its first row is the previous segment's last
        rows.append(seg)
        if s < len(bounds) - 1:
            wp.append(sum(len(r) for r in rows) - 1)
    out = np.vstack(rows)
    wp_arr = np.asarray(wp, dtype=np.int64)
    return WarpResult(out, wp_arr)
