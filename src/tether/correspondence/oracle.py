"""The simulator's ground truth as a matcher: where the surface point under each pixel went.

For each source pixel the oracle re-renders the source scene's depth and segmentation, lifts the
pixel to the 3-D surface point it shows, moves that point with the body it lies on (objects move
rigidly between the two scenes; the table, shelf and robot do not), projects it into the target
camera, and checks the target depth there: a point hidden behind something gets confidence 0.
Objects are paired by role (fruit, container), so a pineapple demo maps onto an apple scene; when
the two differ in size, points keep their place relative to the object (the same spot a perfect
semantic matcher would pick: the middle of a small strawberry, not a point in the air above it).

Rotationally symmetric objects (fruit, bowl, cup: any turn about their axis; basket and boxes:
quarter turns) have no "same point" after a turn, and a camera sees the same spot again. The
oracle therefore moves points with the object's motion *modulo its symmetry*: the part of the
turn about the object's own axis that the symmetry absorbs is dropped. That is the answer a
perfect appearance matcher gives, and the right one for grasping a symmetric object.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from tether.correspondence.base import MatchResult, View, check_pixels, inside
from tether.errors import SimError
from tether.geometry import CameraCalibration, project
from tether.sim import robot
from tether.sim.world import SimWorld

SYMMETRY_ORDER = {"pineapple": 0, "round_fruit": 0, "bowl": 0, "cup": 0, "basket": 4, "box": 4}


def _yaw_of(R: NDArray[np.float64]) -> float:
    return float(np.arctan2(R[1, 0], R[0, 0]))


def _rot_z(a: float) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def symmetric_target_rotation(Rs: NDArray[np.float64], Rt: NDArray[np.float64], order: int
                              ) -> NDArray[np.float64]:
    """The target orientation closest to the source's that the symmetry makes equivalent to Rt.

    ``order`` 0 means any turn about the body z axis is a symmetry; n > 0 means turns by 2π/n.
    """
    # body-frame turn about z that takes Rt's heading back towards Rs's
    dyaw = _yaw_of(Rs) - _yaw_of(Rt)
    if order > 0:
        step = 2 * np.pi / order
        dyaw = step * np.round(dyaw / step)
    return Rt @ _rot_z(dyaw)


def _quat_to_mat(q: NDArray[np.float64]) -> NDArray[np.float64]:
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


class OracleMatcher:
    """Privileged correspondences from simulator state (an upper bound; sim only)."""

    name = "oracle"

    def __init__(self, world: SimWorld, occlusion_tolerance: float = 0.01) -> None:
        self.world = world
        self.occlusion_tolerance = occlusion_tolerance
        self._across: Any = None

    def _other_objects(self, state: dict[str, Any]) -> bool:
        """Whether a view shows other objects than this world's (a demo of another variant)."""
        roles = state.get("roles") or {}
        return (roles.get("fruit", self.world.fruit), roles.get("container", self.world.container)) != (
            self.world.fruit, self.world.container)

    def _objects_for_world(self, state: dict[str, Any]) -> dict[str, dict[str, list[float]]]:
        """Rename a state's objects to this world's objects by role."""
        objs = dict(state["objects"])
        roles = state.get("roles") or {}
        out = {}
        for role, mine in (("fruit", self.world.fruit), ("container", self.world.container)):
            theirs = roles.get(role, mine)
            if theirs in objs:
                out[mine] = objs.pop(theirs)
        out.update({k: v for k, v in objs.items() if k in self.world.object_names})
        return out

    def _size_ratios(self, state: dict[str, Any]) -> dict[str, NDArray[np.float64]]:
        """Per world object, (radius, radius, height) of it over the source scene's object."""
        cfg = self.world.config.objects
        roles = state.get("roles") or {}
        out = {}
        for role, mine in (("fruit", self.world.fruit), ("container", self.world.container)):
            theirs = roles.get(role, mine)
            if theirs != mine and theirs in cfg:
                a, b = cfg[mine], cfg[theirs]
                out[mine] = np.array([a.radius / b.radius, a.radius / b.radius, a.height / b.height])
        return out

    def _render(self, state: dict[str, Any], cam: str) -> tuple[NDArray, NDArray]:
        w = self.world
        qpos = w.data.qpos
        qpos[w._arm_qadr] = robot.HOME_QPOS  # initial observations show the robot at home
        qpos[w._finger_qadr] = robot.FINGER_OPEN
        w.pose_objects(self._objects_for_world(state))
        return w.render_depth(cam), w.render_segmentation(cam)

    def match(self, source: View, pixels: NDArray[np.float64], target: View) -> MatchResult:
        px = check_pixels(pixels, source)
        for v in (source, target):
            if v.sim_state is None or "objects" not in v.sim_state:
                raise SimError(f"oracle matcher needs the scene state of view {v.camera!r}")
            if v.calibration is None:
                raise SimError(f"oracle matcher needs the calibration of view {v.camera!r}")
        w = self.world
        if self._other_objects(source.sim_state) or self._other_objects(target.sim_state):
            # lift each view from its own objects: posing this world's strawberry where the demo's
            # pineapple stood lets pixels above the strawberry fall through to the table
            from tether.sim.correspondence_truth import TruthMatcher

            if self._across is None:
                self._across = TruthMatcher(w, self.occlusion_tolerance)
            return self._across.match(source, px, target)
        for v in (source, target):
            here = w.calibration(v.camera).world_from_camera
            if np.abs(here - v.calibration.world_from_camera).max() > 1e-4:
                raise SimError(
                    f"oracle matcher: view {v.camera!r} was taken from another camera pose than this "
                    "world's (were the demos recorded with a different scene config?)"
                )
        saved = w.get_state()
        try:
            depth_s, seg_s = self._render(source.sim_state, source.camera)
            src_objs = self._objects_for_world(source.sim_state)
            cal_s: CameraCalibration = source.calibration
            h, wd = depth_s.shape
            ui = np.clip(np.round(px[:, 0]).astype(int), 0, wd - 1)
            vi = np.clip(np.round(px[:, 1]).astype(int), 0, h - 1)
            z = depth_s[vi, ui].astype(float)
            rays = np.c_[px, np.ones(len(px))] @ np.linalg.inv(cal_s.K).T
            X = (rays * z[:, None]) @ cal_s.world_from_camera[:3, :3].T + cal_s.world_from_camera[:3, 3]
            geoms = seg_s[vi, ui]
            depth_t, _ = self._render(target.sim_state, target.camera)
            tgt_objs = self._objects_for_world(target.sim_state)
        finally:
            w.set_state(saved)
        scales = self._size_ratios(source.sim_state)
        moved = X.copy()
        for k, g in enumerate(geoms):
            if g < 0:
                continue
            body = w.model.body(w.model.geom_bodyid[g]).name
            if body in src_objs and body in tgt_objs:
                ps, Rs = np.asarray(src_objs[body]["position"]), _quat_to_mat(src_objs[body]["quat"])
                pt, Rt = np.asarray(tgt_objs[body]["position"]), _quat_to_mat(tgt_objs[body]["quat"])
                order = SYMMETRY_ORDER.get(w.config.objects[body].kind, 1)
                if order != 1:
                    Rt = symmetric_target_rotation(Rs, Rt, order)
                moved[k] = Rt @ (scales.get(body, np.ones(3)) * (Rs.T @ (X[k] - ps))) + pt
        uv, zt = project(target.calibration, moved)
        ok = inside(uv, target) & (zt > 0) & (geoms >= 0)
        conf = np.zeros(len(px))
        ht, wt = depth_t.shape
        for k in np.flatnonzero(ok):
            u, v = int(round(uv[k, 0])), int(round(uv[k, 1]))
            seen = float(depth_t[min(v, ht - 1), min(u, wt - 1)])
            conf[k] = 1.0 if seen > zt[k] - self.occlusion_tolerance else 0.0
        return MatchResult(uv, conf)
