"""The oracle matcher in a challenge scene: a point on the cabinet's door (a child body of the
cabinet, which is what moves between scenes) moves with the cabinet."""

from __future__ import annotations

import numpy as np
import pytest

from tether.correspondence.base import View
from tether.geometry import project
from tether.rotations import rot_z
from tether.sim.challenge.config import scene_for
from tether.sim.challenge.scene import hinge_offset, knob_offset
from tether.sim.oracle import OracleMatcher
from tether.sim.world import SimWorld


def _knob_face(w: SimWorld) -> np.ndarray:
    """The front face of the knob's cap (what the static cameras see)."""
    c = w.challenge.part.fixtures  # type: ignore[union-attr]
    cab = w.object_pose("cabinet")
    local = knob_offset(c) - np.array([c.stem[0] / 2 + c.cap[0], 0.0, 0.0])
    return cab.position + rot_z(cab.yaw) @ (hinge_offset(c) + local)


@pytest.mark.parametrize("task,point", [("open-cabinet", _knob_face)])
def test_oracle_moves_a_door_point_with_its_cabinet(task: str, point) -> None:
    with SimWorld(scene_for(task), cameras=["left", "right"]) as w:
        w.truth.reset_scene(np.random.default_rng(0), task)
        before, p0 = w.observe(), point(w)
        w.truth.reset_scene(np.random.default_rng(5), task)
        after, p1 = w.observe(), point(w)
        assert np.linalg.norm(p1 - p0) > 0.01  # the cabinet did move
        oracle = OracleMatcher(w.truth)
        for cam in ("left", "right"):
            px, _ = project(before.calibrations[cam], p0[None])
            want, _ = project(after.calibrations[cam], p1[None])
            m = oracle.match(View.of(before, cam), px, View.of(after, cam))
            assert m.confidence[0] == 1.0
            assert np.linalg.norm(m.pixels[0] - want[0]) < 2.0, cam
