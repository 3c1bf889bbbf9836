"""The ``pose-oracle`` baseline: demos moved with the true object motions (privileged, sim only).

Each segment moves with the pose change of the object it acts on, read from the simulator's
truth (MimicGen-style; the math is :mod:`tether.policies.pose_warp`). For an object that looks
the same turned (a round fruit, a bowl; a basket by quarter turns) the turn closest to the
demo's is used, as a MimicGen user would, so the baseline is a fair privileged upper bound and
not one that spins the gripper with every harmless turn of a bowl.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from tether.policies.base import Plan, PolicyConfig
from tether.policies.pose_warp import IDENTITY, Transform, pose_oracle_targets, pose_warp, relative_transform
from tether.rotations import quat_to_matrix
from tether.sim.correspondence_truth import SYMMETRY_ORDER, symmetric_target_rotation
from tether.sim.tasks import get_task
from tether.sim.truth import SceneRecord, SimTruth
from tether.summary import DemoSummary
from tether.world import Observation


class PoseOraclePolicy:
    name = "pose-oracle"
    privileged = True

    def __init__(self, demos: list[DemoSummary], truth: SimTruth, config: PolicyConfig | None = None,
                 *, symmetry: bool = True) -> None:
        self.demos = list(demos)
        self.truth = truth
        self.config = config or PolicyConfig()
        self.symmetry = symmetry

    def _motion(self, name_then: str, then: SceneRecord, name_now: str, now: SceneRecord) -> Transform:
        a, b = then.objects[name_then], now.objects[name_now]
        Rb, Ra = quat_to_matrix(a["quat"]), quat_to_matrix(b["quat"])
        kind = self.truth.world.config.objects[name_now].kind
        order = SYMMETRY_ORDER.get(kind, 1)
        if self.symmetry and order != 1:
            Ra = symmetric_target_rotation(Rb, Ra, order)
        return relative_transform(Rb, np.asarray(a["position"], float), Ra, np.asarray(b["position"], float))

    def waypoint_transforms(self, demo: DemoSummary, now: SceneRecord) -> list[Transform]:
        """Per waypoint, the true motion of the object it acts on (identity for the table/shelf)."""
        origin = demo.origin("first")
        if origin is None:
            raise ValueError(f"demo {demo.episode} has no stored episode to read its scene from")
        then = self.truth.scene_at(origin)
        task = get_task(demo.task)
        out: list[Transform] = []
        for k in demo.waypoint_idx:
            closing = demo.actions[k, 7] >= 0.5
            # a grasp acts on the moved object; a release on the container it goes into, if any
            role = task.role if closing else ("container" if task.target == "bowl" else None)
            if role is None:
                out.append(IDENTITY)
            else:
                out.append(self._motion(then.roles[role], then, now.roles[role], now))
        return out

    def plan(self, observation: Observation, candidates: Sequence[int] | None = None) -> Plan:
        t0 = time.perf_counter()
        now = self.truth.scene_at(observation.frame_id)
        pool = [d for d in self.demos if candidates is None or d.episode in set(candidates)]
        scored = []
        for d in pool:
            T = self.waypoint_transforms(d, now)
            targets = pose_oracle_targets(d, T)
            scored.append((float(np.linalg.norm(d.waypoints - targets, axis=1).sum()), d, T, targets))
        _, d, T, targets = min(scored, key=lambda x: x[0])
        actions = pose_warp(d.actions, d.waypoint_idx, T, retime=self.config.retime)
        return Plan(actions, d.episode, d.waypoint_idx, targets, [],
                    {"matching": 0.0, "triangulation": 0.0, "warping": time.perf_counter() - t0})
