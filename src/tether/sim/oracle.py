"""The simulator's ground truth as a matcher: where the surface point under each pixel went.

Privileged: it takes the world's truth handle and looks up the scene behind each view by the
view's ``origin`` (a live observation, or a recorded episode's first/last frame). Each scene is
re-rendered (depth and segmentation, robot at home) in a world that holds *its own* objects, each
source pixel is lifted to the 3-D surface point it shows, moved with the body it lies on (objects
move rigidly between the two scenes; the table, shelf and robot do not), projected into the
target camera, and checked against the target depth there: a point hidden behind something gets
confidence 0. Objects are paired by role (fruit, container), so a pineapple demo maps onto an
apple scene; when the two differ in size, points keep their place relative to the object (the
same spot a perfect semantic matcher would pick: the middle of a small strawberry, not a point
in the air above it). The definition lives in :mod:`tether.sim.correspondence_truth`, which the
correspondence benchmark and the ``dense`` matcher's training pairs share.

Lifting a demo from its own objects matters: posing a strawberry where the demo's pineapple stood
and lifting the demo's pixels from it let every grasp pixel above the strawberry's top fall
through to the table and stay put, so the oracle never moved the grasp (strawberry 0/5).

Rotationally symmetric objects (fruit, bowl, cup: any turn about their axis; basket and boxes:
quarter turns) have no "same point" after a turn, and a camera sees the same spot again. The
oracle therefore moves points with the object's motion *modulo its symmetry*: the part of the
turn about the object's own axis that the symmetry absorbs is dropped. That is the answer a
perfect appearance matcher gives, and the right one for grasping a symmetric object.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tether.correspondence.base import MatchResult, View, check_pixels, inside
from tether.errors import SimError
from tether.sim.correspondence_truth import SceneRenderer, map_pixels
from tether.sim.truth import SimTruth


class OracleMatcher:
    """Privileged correspondences from simulator state (an upper bound; sim only)."""

    name = "oracle"
    privileged = True

    def __init__(self, truth: SimTruth, occlusion_tolerance: float = 0.01) -> None:
        if not getattr(truth, "privileged", False):
            raise SimError("the oracle matcher needs the simulator's truth handle (SimWorld.truth)")
        self.truth = truth
        self.world = truth.world
        self.occlusion_tolerance = occlusion_tolerance
        self.scenes = SceneRenderer(truth)

    def close(self) -> None:
        """Close the render-only worlds built for scenes of other objects."""
        self.scenes.close()

    def match(self, source: View, pixels: NDArray[np.float64], target: View) -> MatchResult:
        px = check_pixels(pixels, source)
        states = []
        for v in (source, target):
            if v.origin is None:
                raise SimError(f"oracle matcher: view {v.camera!r} has no origin to look its scene up by")
            states.append(self.truth.scene_at(v.origin))
            if v.calibration is None:
                raise SimError(f"oracle matcher needs the calibration of view {v.camera!r}")
        w = self.world
        for v in (source, target):
            here = w.calibration(v.camera).world_from_camera
            if np.abs(here - v.calibration.world_from_camera).max() > 1e-4:
                raise SimError(
                    f"oracle matcher: view {v.camera!r} was taken from another camera pose than this "
                    "world's (were the demos recorded with a different scene config?)"
                )
        src = self.scenes.render(states[0], source.camera)
        tgt = self.scenes.render(states[1], target.camera)
        uv, visible, _ = map_pixels(src, tgt, px, occlusion_tolerance=self.occlusion_tolerance)
        return MatchResult(uv, (visible & inside(uv, target)).astype(float))
