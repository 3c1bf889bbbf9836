"""Pose warping (MimicGen-style): move each segment of a demo with known object motions.

The math of the ``pose-oracle`` baseline: each segment moves with the pose change of the object
it acts on — the grasp with the moved object, the release with the container it is put into
(the table and shelf do not move) — blended between waypoints by the same spatial α as the
Tether warp, and re-timed. Where the object motions come from is not this module's business:
in simulation the privileged baseline (``tether.sim.pose_oracle``) reads them from the truth.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tether import rotations
from tether.summary import DemoSummary
from tether.warping import interpolation_alpha, retime_segment, segment_bounds

Transform = tuple[NDArray[np.float64], NDArray[np.float64]]  # (R 3x3, t 3)
IDENTITY: Transform = (np.eye(3), np.zeros(3))


def relative_transform(R_before: NDArray[np.float64], t_before: NDArray[np.float64],
                       R_after: NDArray[np.float64], t_after: NDArray[np.float64]) -> Transform:
    """The world-frame motion T with T·before = after."""
    R = R_after @ R_before.T
    return R, t_after - R @ t_before


def pose_warp(actions: NDArray[np.float64], waypoint_idx: NDArray[np.int64],
              transforms: list[Transform], retime: bool = True) -> NDArray[np.float64]:
    """Move each segment with its end transforms, blended by the spatial α of the Tether warp."""
    acts = np.asarray(actions, float)
    idx = np.asarray(waypoint_idx, int)
    ends = [acts[0, :3], *acts[idx, :3], acts[-1, :3]]
    T = [IDENTITY, *transforms, transforms[-1]]
    rows = []
    bounds = segment_bounds(len(acts), idx)
    for s, (a, b) in enumerate(bounds):
        seg = acts[a : b + 1]
        (R0, t0), (R1, t1) = T[s], T[s + 1]
        last = s == len(idx)
        alpha = np.ones(len(seg)) if last else interpolation_alpha(seg[:, :3], ends[s], ends[s + 1])
        if last:
            R0, t0 = R1, t1
        p0 = seg[:, :3] @ R0.T + t0
        p1 = seg[:, :3] @ R1.T + t1
        pos = (1 - alpha)[:, None] * p0 + alpha[:, None] * p1
        q0 = np.atleast_2d(rotations.quat_multiply(rotations.matrix_to_quat(R0), seg[:, 3:7]))
        q1 = np.atleast_2d(rotations.quat_multiply(rotations.matrix_to_quat(R1), seg[:, 3:7]))
        quats = np.array([rotations.slerp(a0, a1, t) for a0, a1, t in zip(q0, q1, alpha, strict=True)])
        if retime:
            pos, quats = retime_segment(seg[:, :3], pos, quats)
        grip = np.full(len(pos), seg[0, 7])
        grip[-1] = seg[-1, 7]
        block = np.c_[pos, quats, grip]
        rows.append(block if s == 0 else block[1:])
    out = np.vstack(rows)
    out[:, 3:7] = rotations.continuous_signs(out[:, 3:7])
    return out


def pose_oracle_targets(demo: DemoSummary, transforms: list[Transform]) -> NDArray[np.float64]:
    return np.array([R @ w + t for w, (R, t) in zip(demo.waypoints, transforms, strict=True)])
