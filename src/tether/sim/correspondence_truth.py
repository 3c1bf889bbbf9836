"""Ground-truth correspondences from the simulator, for benchmarks and matcher training only.

This is the one place outside the oracle matcher that reads privileged simulator state to say
where a pixel went. Everything that needs the truth (``benchmarks/correspondence.py``, the render
pairs that ``benchmarks/train_matcher.py`` learns from) goes through it, so when the oracle moves
behind the simulator's truth handle only this module changes. Matchers never see any of it.

Two entry points share one definition of "where a point went" (the oracle's): a surface point
keeps its place relative to its object, objects are paired by role (fruit, container), sizes are
normalised per axis (radius, radius, height), the turn about a symmetric object's axis is dropped,
static things (table, shelf, robot at home) stay put, and a point hidden in the target (its target
depth is further than what the target camera sees) is not visible.

* :func:`oracle_correspondence` asks the oracle matcher itself (one world, the target's objects).
* :func:`render_truth` + :func:`map_pixels` render each scene in *its own* world (so a pineapple
  demo is lifted from the pineapple, not from the apple posed where the pineapple stood) and map
  pixels in numpy: what the benchmark's cross-object rows and the training pairs use.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tether.geometry import CameraCalibration, project
from tether.rotations import quat_to_matrix, rot_z, yaw_of_matrix
from tether.sim import robot
from tether.sim.world import SimWorld

FloatArray = NDArray[np.float64]

# turns about the object's own axis that leave it looking the same: 0 = any, n = 2π/n
SYMMETRY_ORDER = {"pineapple": 0, "round_fruit": 0, "bowl": 0, "cup": 0, "basket": 4, "box": 4}
STATIC = -1  # label of pixels on the table, shelf, robot and walls


@dataclass(frozen=True)
class ObjectFrame:
    """An object's pose and the sizes its points are normalised by."""

    role: str
    position: FloatArray  # base centre, world frame
    rotation: FloatArray  # (3, 3) world from object
    size: FloatArray  # (radius, radius, height)
    symmetry: int


@dataclass(frozen=True)
class TruthRender:
    """Depth and per-pixel object labels of one camera's view of one scene."""

    camera: str
    calibration: CameraCalibration
    depth: NDArray[np.float32]  # (H, W) metres along the optical axis
    labels: NDArray[np.int8]  # (H, W) index into ``objects``, or STATIC
    objects: tuple[ObjectFrame, ...]


def scene_state(world: SimWorld) -> dict[str, Any]:
    """The world's object poses and roles now: what :func:`render_truth` re-poses later."""
    return {"objects": world.object_state(), "roles": {"fruit": world.fruit, "container": world.container}}


def render_truth(world: SimWorld, camera: str, state: dict[str, Any] | None = None) -> TruthRender:
    """Depth and object labels of ``camera`` with the robot at home and objects as in ``state``.

    ``state`` holds this world's own objects (``scene_state`` of it, or a recorded episode's
    initial objects); None renders the world as it is. The simulation is put back afterwards.
    """
    w = world
    saved = w.get_state()
    try:
        w.data.qpos[w._arm_qadr] = robot.HOME_QPOS  # initial observations show the robot at home
        w.data.qpos[w._finger_qadr] = robot.FINGER_OPEN
        if state is not None:
            w.pose_objects({k: v for k, v in state["objects"].items() if k in w.object_names})
        else:
            w.pose_objects({})
        depth = w.render_depth(camera)
        seg = w.render_segmentation(camera)
        poses = w.object_poses()
        cal = w.calibration(camera)
    finally:
        w.set_state(saved)
    roles = {w.fruit: "fruit", w.container: "container"}
    names = [n for n in w.object_names if n in roles]
    frames = []
    for n in names:
        o = w.config.objects[n]
        p = poses[n]
        frames.append(ObjectFrame(roles[n], p.position.copy(), quat_to_matrix(p.quat),
                                  np.array([o.radius, o.radius, o.height]), SYMMETRY_ORDER.get(o.kind, 1)))
    body_of_geom = w.model.geom_bodyid
    label_of_body = np.full(w.model.nbody, STATIC, np.int8)
    for i, n in enumerate(names):
        label_of_body[w.model.body(n).id] = i
    labels = np.full(seg.shape, STATIC, np.int8)
    on = seg >= 0
    labels[on] = label_of_body[body_of_geom[seg[on]]]
    return TruthRender(camera, cal, depth.astype(np.float32), labels, tuple(frames))


def lift(render: TruthRender, pixels: FloatArray) -> FloatArray:
    """World points seen at ``pixels`` (nearest pixel's depth)."""
    cal = render.calibration
    h, w = render.depth.shape
    ui = np.clip(np.round(pixels[:, 0]).astype(int), 0, w - 1)
    vi = np.clip(np.round(pixels[:, 1]).astype(int), 0, h - 1)
    z = render.depth[vi, ui].astype(float)
    rays = np.c_[pixels, np.ones(len(pixels))] @ np.linalg.inv(cal.K).T
    return (rays * z[:, None]) @ cal.world_from_camera[:3, :3].T + cal.world_from_camera[:3, 3]


def _target_rotation(src: ObjectFrame, tgt: ObjectFrame, symmetric: bool = True) -> FloatArray:
    """The target's orientation, less the part of its turn that the symmetry absorbs."""
    if not symmetric:
        return tgt.rotation
    order = tgt.symmetry if tgt.symmetry == src.symmetry else min(tgt.symmetry, src.symmetry)
    if order == 1:
        return tgt.rotation
    dyaw = yaw_of_matrix(src.rotation) - yaw_of_matrix(tgt.rotation)
    if order > 0:
        step = 2 * np.pi / order
        dyaw = step * np.round(dyaw / step)
    return tgt.rotation @ rot_z(dyaw)


def map_pixels(source: TruthRender, target: TruthRender, pixels: Any, *, occlusion_tolerance: float = 0.01,
               symmetric: bool = True) -> tuple[FloatArray, NDArray[np.bool_], NDArray[np.int8]]:
    """Where source pixels went in the target: (target pixels, visible, source labels).

    Objects are paired by role; a source object whose role the target lacks gives not-visible.
    ``symmetric=False`` follows the full turn (the textured surface point itself).
    """
    px = np.asarray(pixels, float).reshape(-1, 2)
    X = lift(source, px)
    h, w = source.depth.shape
    ui = np.clip(np.round(px[:, 0]).astype(int), 0, w - 1)
    vi = np.clip(np.round(px[:, 1]).astype(int), 0, h - 1)
    lab = source.labels[vi, ui]
    moved = X.copy()
    paired = np.ones(len(px), bool)
    by_role = {f.role: f for f in target.objects}
    for i, s in enumerate(source.objects):
        sel = lab == i
        if not sel.any():
            continue
        t = by_role.get(s.role)
        if t is None:
            paired[sel] = False
            continue
        Rt = _target_rotation(s, t, symmetric)
        local = (X[sel] - s.position) @ s.rotation  # rows: Rs.T @ (x - ps)
        moved[sel] = (local * (t.size / s.size)) @ Rt.T + t.position
    uv, zt = project(target.calibration, moved)
    ht, wt = target.depth.shape
    ok = paired & (zt > 0) & (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] <= wt - 1) & (uv[:, 1] <= ht - 1)
    vis = np.zeros(len(px), bool)
    if ok.any():
        tu = np.clip(np.round(uv[ok, 0]).astype(int), 0, wt - 1)
        tv = np.clip(np.round(uv[ok, 1]).astype(int), 0, ht - 1)
        vis[ok] = target.depth[tv, tu] > zt[ok] - occlusion_tolerance
    return uv, vis, lab


def oracle_correspondence(world: SimWorld, source_state: dict[str, Any], target_state: dict[str, Any],
                          camera: str, pixels: Any) -> tuple[FloatArray, NDArray[np.bool_]]:
    """The oracle matcher's answer for ``pixels`` of ``camera``: (target pixels, visible).

    ``world`` holds the target's objects; the states are ``{"objects": ..., "roles": ...}`` as
    recorded episodes and :func:`scene_state` give them. The oracle lifts source pixels from
    ``world``'s objects posed where the source objects stood (for a variant, the apple posed as
    the demo's pineapple was), which :func:`map_pixels` does not.
    """
    from tether.correspondence.base import View
    from tether.correspondence.oracle import OracleMatcher

    cal = world.calibration(camera)
    h, w = cal.height, cal.width
    blank = np.zeros((h, w, 3), np.uint8)
    src = View(blank, camera, cal, source_state)
    tgt = View(blank, camera, cal, target_state)
    res = OracleMatcher(world).match(src, np.asarray(pixels, float), tgt)
    return res.pixels, res.confidence > 0


class TruthMatcher:
    """Privileged matcher from :func:`map_pixels`: each view is lifted in a world of its own objects.

    Unlike the ``oracle`` backend, which renders the source scene with the *target's* objects
    (for a variant: the strawberry posed where the demo's pineapple stood, so pixels above the
    strawberry's top fall through to the table and stay put), the source view is rendered with the
    objects it was recorded with. Sim only; it reads the views' scene state.
    """

    name = "truth"

    def __init__(self, world: SimWorld, occlusion_tolerance: float = 0.01) -> None:
        self.world = world
        self.occlusion_tolerance = occlusion_tolerance
        self._worlds: dict[tuple[str, str], SimWorld] = {(world.fruit, world.container): world}

    def _world_for(self, state: dict[str, Any]) -> SimWorld:
        from dataclasses import replace

        roles = state.get("roles") or {"fruit": self.world.fruit, "container": self.world.container}
        key = (roles["fruit"], roles["container"])
        if key not in self._worlds:
            cfg = replace(self.world.config, fruit=key[0], container=key[1])
            self._worlds[key] = SimWorld(cfg, cameras=self.world.camera_names)
        return self._worlds[key]

    def match(self, source: Any, pixels: Any, target: Any) -> Any:
        from tether.correspondence.base import MatchResult, check_pixels

        px = check_pixels(pixels, source)
        for v in (source, target):
            if v.sim_state is None or "objects" not in v.sim_state:
                raise ValueError(f"truth matcher needs the scene state of view {v.camera!r}")
        src = render_truth(self._world_for(source.sim_state), source.camera, source.sim_state)
        tgt = render_truth(self._world_for(target.sim_state), target.camera, target.sim_state)
        uv, vis, _ = map_pixels(src, tgt, px, occlusion_tolerance=self.occlusion_tolerance)
        return MatchResult(uv, vis.astype(float))
