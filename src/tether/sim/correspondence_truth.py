"""Ground-truth correspondences from the simulator's truth handle (:class:`~tether.sim.truth.SimTruth`).

One definition of "where a pixel went", shared by the oracle matcher, the correspondence
benchmark and the render pairs the ``dense`` matcher is trained on: a surface point keeps its
place relative to its object; objects are paired by role (fruit, container; a distractor with
itself); sizes are normalised per axis (radius, radius, height), so across instances a point
keeps its *relative* place (the middle of a small strawberry, not a point in the air above it);
the turn about a symmetric object's axis is dropped; static things (table, shelf, the robot at
home) stay put; a point hidden in the target (further than what the target camera sees there)
is not visible, and a pixel that shows nothing has no correspondence.

Each scene is rendered in a world holding *its own* objects (:class:`SceneRenderer`): a pineapple
demo is lifted from the pineapple, not from a strawberry posed where the pineapple stood (whose
pixels above the strawberry's top would fall through to the table).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tether.errors import SimError
from tether.geometry import CameraCalibration, project
from tether.rotations import quat_to_matrix, rot_z, yaw_of_matrix
from tether.sim import robot
from tether.sim.truth import SceneRecord, SimTruth

FloatArray = NDArray[np.float64]

# turns about the object's own axis that leave it looking the same: 0 = any, n = 2π/n
SYMMETRY_ORDER = {"pineapple": 0, "round_fruit": 0, "bowl": 0, "cup": 0, "basket": 4, "box": 4,
                  "pod": 0}  # challenge fixtures by body name (the pod is a cylinder; the rest turn little)
STATIC = -1  # label of pixels on the table, shelf, robot and walls
NOTHING = -2  # label of pixels that show no geometry at all


@dataclass(frozen=True)
class ObjectFrame:
    """An object's pose and the sizes its points are normalised by."""

    role: str  # "fruit", "container", or "distractor:<name>"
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
    labels: NDArray[np.int8]  # (H, W) index into ``objects``, STATIC or NOTHING
    objects: tuple[ObjectFrame, ...]


def _roles(truth: SimTruth) -> dict[str, str]:
    w = truth.world
    out = {w.fruit: "fruit", w.container: "container"}
    out.update({n: f"distractor:{n}" for n in w.object_names if n not in out})
    return out


def holds_objects_of(truth: SimTruth, scene: SceneRecord) -> bool:
    """Whether ``truth``'s world has the scene's fruit and container (so it can render it)."""
    w = truth.world
    roles = scene.roles or {}
    return roles.get("fruit", w.fruit) == w.fruit and roles.get("container", w.container) == w.container


def render_truth(truth: SimTruth, camera: str, scene: SceneRecord | None = None) -> TruthRender:
    """Depth and object labels of ``camera`` with the robot at home and objects as in ``scene``.

    ``scene`` must show this world's own fruit and container (:class:`SceneRenderer` finds a
    world that does); None renders the objects where they are now. The simulation is put back.
    """
    w = truth.world
    if scene is not None and not holds_objects_of(truth, scene):
        raise SimError(f"scene with {scene.roles} cannot be rendered in a world of {w.fruit}/{w.container}; "
                       "use SceneRenderer")
    saved = w.get_state()
    try:
        w.data.qpos[w._arm_qadr] = robot.HOME_QPOS  # initial observations show the robot at home
        w.data.qpos[w._finger_qadr] = robot.FINGER_OPEN
        objects = {} if scene is None else scene.objects
        w.pose_objects({k: v for k, v in objects.items() if k in w.object_names})  # and forward kinematics
        depth = truth.render_depth(camera)
        seg = truth.render_segmentation(camera)
        poses = truth.object_poses()
        cal = w.calibration(camera)
    finally:
        w.set_state(saved)
    roles = _roles(truth)
    names = [n for n in w.object_names if n in roles]
    frames = []
    for n in names:
        p = poses[n]
        o = w.config.objects.get(n)
        if o is not None:
            size, kind = np.array([o.radius, o.radius, o.height]), o.kind
        else:  # a challenge fixture (cabinet, board, pod): never swapped for another, so no size ratio
            size, kind = np.ones(3), n
        frames.append(ObjectFrame(roles[n], p.position.copy(), quat_to_matrix(p.quat), size,
                                  SYMMETRY_ORDER.get(kind, 1)))
    label_of_body = np.full(w.model.nbody, STATIC, np.int8)
    for i, n in enumerate(names):
        label_of_body[w.model.body(n).id] = i
    labels = np.full(seg.shape, NOTHING, np.int8)
    on = seg >= 0
    # a part of an articulated object (a cabinet's door) moves with its root body; both scenes start
    # with the joints as they were reset (a closed door)
    labels[on] = label_of_body[w.model.body_rootid[w.model.geom_bodyid[seg[on]]]]
    return TruthRender(camera, cal, depth.astype(np.float32), labels, tuple(frames))


class SceneRenderer:
    """Renders recorded scenes, each in a world that holds that scene's own objects.

    The truth's own world renders scenes of its objects; a scene of other objects (a pineapple
    demo behind an apple trial) gets a render-only sibling world of the same config with the
    scene's fruit and container, built once and kept.
    """

    def __init__(self, truth: SimTruth) -> None:
        self.truth = truth
        self._others: dict[tuple[str, str], SimTruth] = {}

    def truth_for(self, scene: SceneRecord) -> SimTruth:
        if holds_objects_of(self.truth, scene):
            return self.truth
        w = self.truth.world
        key = (scene.roles.get("fruit", w.fruit), scene.roles.get("container", w.container))
        other = self._others.get(key)
        if other is None:
            from tether.sim.world import SimWorld

            missing = [n for n in key if n not in w.config.objects]
            if missing:
                raise SimError(f"the scene shows {', '.join(missing)}, which this world's config lacks")
            cfg = replace(w.config, fruit=key[0], container=key[1])
            other = SimWorld(cfg, cameras=list(w.camera_names)).truth
            self._others[key] = other
        return other

    def render(self, scene: SceneRecord, camera: str) -> TruthRender:
        return render_truth(self.truth_for(scene), camera, scene)

    def close(self) -> None:
        for t in self._others.values():
            t.world.close()
        self._others.clear()


def lift(render: TruthRender, pixels: FloatArray) -> FloatArray:
    """World points seen at ``pixels`` (nearest pixel's depth)."""
    cal = render.calibration
    h, w = render.depth.shape
    ui = np.clip(np.round(pixels[:, 0]).astype(int), 0, w - 1)
    vi = np.clip(np.round(pixels[:, 1]).astype(int), 0, h - 1)
    z = render.depth[vi, ui].astype(float)
    rays = np.c_[pixels, np.ones(len(pixels))] @ np.linalg.inv(cal.K).T
    return (rays * z[:, None]) @ cal.world_from_camera[:3, :3].T + cal.world_from_camera[:3, 3]


def symmetric_target_rotation(Rs: FloatArray, Rt: FloatArray, order: int) -> FloatArray:
    """The target orientation closest to the source's that the symmetry makes equivalent to Rt.

    ``order`` 0 means any turn about the body z axis is a symmetry; n > 0 means turns by 2π/n;
    1 means none.
    """
    if order == 1:
        return Rt
    dyaw = yaw_of_matrix(Rs) - yaw_of_matrix(Rt)
    if order > 0:
        step = 2 * np.pi / order
        dyaw = step * np.round(dyaw / step)
    return Rt @ rot_z(dyaw)


def map_pixels(source: TruthRender, target: TruthRender, pixels: Any, *, occlusion_tolerance: float = 0.01,
               symmetric: bool = True) -> tuple[FloatArray, NDArray[np.bool_], NDArray[np.int8]]:
    """Where source pixels went in the target: (target pixels, visible, source labels).

    A source object whose role the target lacks, and a pixel that shows nothing, give
    not-visible. ``symmetric=False`` follows the full turn (the textured surface point itself).
    """
    px = np.asarray(pixels, float).reshape(-1, 2)
    X = lift(source, px)
    h, w = source.depth.shape
    ui = np.clip(np.round(px[:, 0]).astype(int), 0, w - 1)
    vi = np.clip(np.round(px[:, 1]).astype(int), 0, h - 1)
    lab = source.labels[vi, ui]
    moved = X.copy()
    paired = lab != NOTHING
    by_role = {f.role: f for f in target.objects}
    for i, s in enumerate(source.objects):
        sel = lab == i
        if not sel.any():
            continue
        t = by_role.get(s.role)
        if t is None:
            paired[sel] = False
            continue
        order = t.symmetry if t.symmetry == s.symmetry else min(t.symmetry, s.symmetry)
        Rt = symmetric_target_rotation(s.rotation, t.rotation, order) if symmetric else t.rotation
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
