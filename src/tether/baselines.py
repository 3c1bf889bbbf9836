"""Baselines in the same harness as the Tether policy.

* ``replay``: the demo the Tether score would choose, executed as recorded (no warping).
* ``pose-oracle`` (MimicGen-style): each segment moves with the true pose change of the object it
  acts on — the grasp with the moved object, the release with the container it is put into (the
  table and shelf do not move) — blended between waypoints like the Tether warp and re-timed.
  It reads object poses from the simulator: privileged, and blind to object symmetry.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from tether.sim.tasks import get_task
from tether.summary import DemoSummary
from tether.warping import interpolation_alpha, retime_segment, segment_bounds

Transform = tuple[NDArray[np.float64], NDArray[np.float64]]  # (R 3x3, t 3)


def _pose(obj: dict[str, list[float]]) -> Transform:
    w, x, y, z = obj["quat"]
    return Rotation.from_quat([x, y, z, w]).as_matrix(), np.asarray(obj["position"], float)


def relative_transform(before: dict[str, list[float]], after: dict[str, list[float]]) -> Transform:
    """The world-frame motion T with T·before = after."""
    Rb, tb = _pose(before)
    Ra, ta = _pose(after)
    R = Ra @ Rb.T
    return R, ta - R @ tb


def waypoint_transforms(demo: DemoSummary, now: dict[str, dict[str, list[float]]],
                        roles_now: dict[str, str]) -> list[Transform]:
    """Per waypoint, the true motion of the object it acts on (identity for the table/shelf)."""
    if demo.sim_state is None:
        raise ValueError(f"demo {demo.episode} has no recorded scene state (pose-oracle needs sim)")
    task = get_task(demo.task)
    then = demo.sim_state["objects"]
    roles_then = demo.sim_state.get("roles", {"fruit": "pineapple", "container": "bowl"})
    identity: Transform = (np.eye(3), np.zeros(3))
    out: list[Transform] = []
    for k in demo.waypoint_idx:
        closing = demo.actions[k, 7] >= 0.5
        # a grasp acts on the moved object; a release on the container it goes into, if any
        role = task.role if closing else ("container" if task.target == "bowl" else None)
        if role is None:
            out.append(identity)
        else:
            out.append(relative_transform(then[roles_then[role]], now[roles_now[role]]))
    return out


def pose_warp(actions: NDArray[np.float64], waypoint_idx: NDArray[np.int64],
              transforms: list[Transform], retime: bool = True) -> NDArray[np.float64]:
    """Move each segment with its end transforms, blended by the spatial α of the Tether warp."""
    acts = np.asarray(actions, float)
    idx = np.asarray(waypoint_idx, int)
    ends = [acts[0, :3], *acts[idx, :3], acts[-1, :3]]
    identity: Transform = (np.eye(3), np.zeros(3))
    T = [identity, *transforms, transforms[-1]]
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
        rot = Rotation.from_quat(np.c_[seg[:, 4:7], seg[:, 3:4]])
        r0 = Rotation.from_matrix(R0) * rot
        r1 = Rotation.from_matrix(R1) * rot
        quats = np.empty((len(seg), 4))
        for i in range(len(seg)):
            slerp = Slerp([0.0, 1.0], Rotation.concatenate([r0[i], r1[i]]))
            x, y, z, w = slerp(alpha[i]).as_quat()
            quats[i] = (w, x, y, z)
        if retime:
            pos, quats = retime_segment(seg[:, :3], pos, quats)
        grip = np.full(len(pos), seg[0, 7])
        grip[-1] = seg[-1, 7]
        block = np.c_[pos, quats, grip]
        rows.append(block if s == 0 else block[1:])
    out = np.vstack(rows)
    for i in range(1, len(out)):  # continuous quaternion signs
        if np.dot(out[i, 3:7], out[i - 1, 3:7]) < 0:
            out[i, 3:7] *= -1
    return out


def pose_oracle_targets(demo: DemoSummary, transforms: list[Transform]) -> NDArray[np.float64]:
    return np.array([R @ w + t for w, (R, t) in zip(demo.waypoints, transforms, strict=True)])
