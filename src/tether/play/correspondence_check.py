"""A weight-light success check from correspondences alone (no VLM, no simulator state).

At the end of a demo the moved object rests under the last waypoint (where the gripper let go).
Matching that keypoint from the demo's final frames into the rollout's final frames and
triangulating it says where the object ended up in the new scene; the attempt counts as a success
when that point lies within ``tolerance`` of the warped plan's last waypoint.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from tether.correspondence.base import Matcher, View
from tether.errors import TetherError
from tether.geometry import CameraCalibration, triangulate_midpoint
from tether.play.interfaces import EvaluatorError, Images, TaskSpec, Verdict
from tether.summary import DemoSummary


class CorrespondenceEvaluator:
    """Final keypoint within ``tolerance`` (m) of the release point; call :meth:`bind` first."""

    name = "correspondence"

    def __init__(self, matcher: Matcher, tolerance: float = 0.10,
                 cameras: tuple[str, str] = ("left", "right")) -> None:
        self.matcher = matcher
        self.tolerance = tolerance
        self.cameras = cameras
        self._bound: tuple[Any, ...] | None = None

    def bind(self, demo: DemoSummary, demo_final: dict[str, NDArray[np.uint8]],
             release: NDArray[np.float64], calibration: dict[str, CameraCalibration],
             demo_final_state: dict[str, Any] | None = None, after_state: dict[str, Any] | None = None,
             ) -> None:
        """The attempt's source demo, its final frames, the plan's last waypoint, the cameras.

        The scene states are for simulator-only matchers (the oracle); real matchers ignore them.
        """
        self._bound = (demo, demo_final, np.asarray(release, float), calibration, demo_final_state,
                       after_state)

    def evaluate(self, before: Images, after: Images, task: TaskSpec) -> Verdict:
        if self._bound is None:
            raise EvaluatorError("correspondence check: bind() was not called for this attempt")
        demo, final, release, calib, final_state, after_state = self._bound
        self._bound = None
        a, b = self.cameras
        try:
            px = {}
            for c in (a, b):
                src = View(final[c], c, demo.calibration[c], final_state)
                dst = View(after[c], c, calib[c], after_state)
                px[c] = self.matcher.match(src, demo.keypoints[c][-1:], dst).pixels
            point, gap = triangulate_midpoint(calib[a], px[a], calib[b], px[b])
        except (KeyError, ValueError, TetherError) as exc:
            raise EvaluatorError(f"correspondence check failed: {exc}") from exc
        dist = float(np.linalg.norm(np.ravel(point) - release))
        ok = dist < self.tolerance and float(gap[0]) < 0.10
        return Verdict(ok, f"final keypoint {dist:.3f} m from the release point (ray gap {gap[0]:.3f} m)",
                       self.name)
