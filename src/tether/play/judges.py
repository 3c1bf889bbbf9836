"""A weight-light success check from correspondences alone (no VLM, no simulator state).

At the end of a demo the moved object rests under the last waypoint (where the gripper let go).
Matching that keypoint from the demo's final frames into the rollout's final frames and
triangulating it says where the object ended up in the new scene; the attempt counts as a success
when that point lies within ``tolerance`` of the warped plan's last waypoint. It is privileged
exactly when its matcher is (the simulator's oracle).
"""

from __future__ import annotations

import numpy as np

from tether.correspondence.base import Matcher, View
from tether.errors import TetherError
from tether.geometry import triangulate_midpoint
from tether.interfaces import EvaluatorError, JudgeContext, Verdict
from tether.world import Observation


class CorrespondenceJudge:
    """Final keypoint within ``tolerance`` (m) of the release point."""

    name = "correspondence"
    asynchronous = False  # it shares the policy's matcher, which is not thread-safe

    def __init__(self, matcher: Matcher, tolerance: float = 0.10,
                 cameras: tuple[str, str] = ("left", "right")) -> None:
        self.matcher = matcher
        self.tolerance = tolerance
        self.cameras = cameras

    @property
    def privileged(self) -> bool:
        return bool(getattr(self.matcher, "privileged", False))

    def judge(self, before: Observation, after: Observation, context: JudgeContext) -> Verdict:
        demo, targets = context.source, context.targets
        if demo is None or targets is None or demo.final_images is None:
            raise EvaluatorError("correspondence check: needs the source demo's final frames and the plan")
        a, b = self.cameras
        try:
            after.require(self.cameras)
            px = {}
            for c in (a, b):
                src = View(demo.final_images[c], c, demo.calibration[c], demo.origin("last"), persistent=True)
                px[c] = self.matcher.match(src, demo.keypoints[c][-1:], View.of(after, c)).pixels
            point, gap = triangulate_midpoint(after.calibrations[a], px[a], after.calibrations[b], px[b])
        except (KeyError, ValueError, TetherError) as exc:
            raise EvaluatorError(f"correspondence check failed: {exc}") from exc
        release = np.asarray(targets, float)[-1]
        dist = float(np.linalg.norm(np.ravel(point) - release))
        ok = dist < self.tolerance and float(gap[0]) < 0.10
        return Verdict(ok, f"final keypoint {dist:.3f} m from the release point (ray gap {gap[0]:.3f} m)",
                       self.name, privileged=self.privileged)
