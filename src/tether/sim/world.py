"""The simulated play world: 15 Hz end-effector control, cameras, calibration and scene state.

``SimWorld`` implements :class:`tether.world.World` (``observe``, ``execute``, ``go_home``), which
is all the method sees. Actions are TCP poses (xyz + wxyz quaternion) with a binary gripper
command; each ``step`` solves IK once and sub-steps the physics ``physics_substeps`` times.
Everything only a simulator knows (object poses, predicates, resets, depth and segmentation) is
reached through :attr:`SimWorld.truth`, the privileged handle (:class:`tether.sim.truth.SimTruth`).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import cv2
import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tether import rotations
from tether.errors import SimError
from tether.geometry import CameraCalibration, intrinsics_from_fovy
from tether.sim import robot
from tether.sim.config import SceneConfig, load_config
from tether.sim.frames import FramePool
from tether.sim.ik import TcpIK
from tether.sim.scene import BOTTOM_THICKNESS, build_mjcf
from tether.world import Observation, Outcome, Recording, RobotState, Workspace

if TYPE_CHECKING:
    from tether.sim.challenge.runtime import ChallengeRuntime
    from tether.sim.truth import SimTruth

_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class ObjectPose:
    position: NDArray[np.float64]  # base centre, world frame
    quat: NDArray[np.float64]  # wxyz

    @property
    def up(self) -> NDArray[np.float64]:
        return rotations.up_axis(self.quat)

    @property
    def yaw(self) -> float:
        return rotations.yaw_of(self.quat)


HOME_JOINT_SPEED = 1.0  # rad/s of the fastest joint on the way home (the Panda allows ~2.2)
HOME_SETTLE_S = 0.3  # s held at home before the next observation
_world_ids = itertools.count()


@dataclass
class _Scratch:
    """One camera's reusable frames: the raw render, and the sensor's noise and gained image
    (float32, one channel of H x 3W, as OpenCV draws them)."""

    raw: NDArray[np.uint8]
    noise: NDArray[np.float32]
    scaled: NDArray[np.float32]

    @classmethod
    def of(cls, height: int, width: int) -> _Scratch:
        flat = (height, width * 3)
        return cls(np.empty((height, width, 3), np.uint8), np.empty(flat, np.float32),
                   np.empty(flat, np.float32))


class SimWorld:
    """MuJoCo world built from a scene config. Not thread-safe; one per process or thread."""

    def __init__(
        self,
        config: SceneConfig | None = None,
        *,
        variant: str | None = None,
        render: bool = True,
        cameras: list[str] | None = None,
        noise_seed: int = 0,
        mjcf: str | None = None,
    ) -> None:
        """``noise_seed`` seeds the camera noise and the light's drift (``[lighting]``, per-camera
        ``read_noise``/``gain_jitter`` in the config), so a run is reproducible. ``mjcf``: a prebuilt
        model of this config (e.g. with procedural meshes, sim/procedural.py)."""
        cfg = (config or load_config()).with_variant(variant)
        self.config = cfg
        self.variant = variant or "default"
        self.distractor_names = [n for n, o in cfg.objects.items() if o.role == "distractor"][
            : cfg.distractors
        ]
        self.model = mujoco.MjModel.from_xml_string(mjcf or build_mjcf(cfg, self.distractor_names))
        self.data = mujoco.MjData(self.model)
        self.fruit = cfg.fruit
        self.container = cfg.container
        self.object_names = [self.fruit, self.container, *self.distractor_names]
        self.challenge: ChallengeRuntime | None = None
        if cfg.challenge is not None:  # fixtures, marks, door: tether.sim.challenge
            from tether.sim.challenge.runtime import ChallengeRuntime

            self.challenge = ChallengeRuntime(self, cfg.challenge)
            self.object_names += self.challenge.bodies
        self._arm_qadr = [self.model.joint(n).qposadr[0] for n in robot.JOINT_NAMES]
        self._arm_dadr = [self.model.joint(n).dofadr[0] for n in robot.JOINT_NAMES]
        self._finger_qadr = [self.model.joint(n).qposadr[0] for n in ("finger_left", "finger_right")]
        self._obj_qadr = {n: self.model.joint(f"{n}_joint").qposadr[0] for n in self.object_names}
        self._obj_dadr = {n: self.model.joint(f"{n}_joint").dofadr[0] for n in self.object_names}
        self._tcp = self.model.site(robot.TCP_SITE).id
        self.ik = TcpIK()
        self.camera_names = list(cameras) if cameras is not None else list(cfg.cameras)
        for c in self.camera_names:
            if c not in cfg.cameras:
                raise SimError(f"unknown camera {c!r}; the config has {', '.join(cfg.cameras)}")
        self._renderers: dict[str, mujoco.Renderer] = {}
        self._scratch: dict[str, _Scratch] = {}  # per camera: the raw render, the sensor's noise and gain
        self.frame_pool = FramePool()  # rollouts' frame memory, reused
        self.render_enabled = render
        self._camera_rng = np.random.default_rng(noise_seed)
        self._light_base = (self.model.light_diffuse.copy(), self.model.light_dir.copy(),
                            self.model.vis.headlight.ambient.copy(), self.model.vis.headlight.diffuse.copy())
        # the light drifts between episodes, not within one: the first execute after a reset, a
        # trip home or a reseed draws a new light (a closed-loop policy executes many pieces)
        self._relight_due = True
        self.gripper_closed = False
        self.last_action: NDArray[np.float64] | None = None
        self.time_steps = 0
        self._uid = f"sim{next(_world_ids)}"
        self._frames = itertools.count()
        self.reset_robot()
        mujoco.mj_forward(self.model, self.data)

    # --- lifecycle ---------------------------------------------------------------------------

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def dt(self) -> float:
        return 1.0 / self.config.control_hz

    def reset_robot(self, q: NDArray[np.float64] | None = None) -> None:
        q = robot.HOME_QPOS if q is None else np.asarray(q, float)
        self.data.qpos[self._arm_qadr] = q
        self.data.qvel[self._arm_dadr] = 0.0
        self.data.qpos[self._finger_qadr] = robot.FINGER_OPEN
        self.data.ctrl[:7] = q
        self.data.ctrl[7] = robot.FINGER_OPEN
        self.gripper_closed = False
        self.ik.reset(q)
        self.last_action = None
        # positions of sites (the TCP) follow qpos only after forward kinematics: without this,
        # the next hold_action() would steer the arm back to where it was before the reset
        mujoco.mj_forward(self.model, self.data)

    def set_object_pose(self, name: str, position, yaw: float = 0.0, quat=None) -> None:
        if name not in self._obj_qadr:
            raise SimError(f"unknown object {name!r}; the scene has {', '.join(self.object_names)}")
        a = self._obj_qadr[name]
        self.data.qpos[a : a + 3] = position
        self.data.qpos[a + 3 : a + 7] = rotations.yaw_quat(yaw) if quat is None else quat
        d = self._obj_dadr[name]
        self.data.qvel[d : d + 6] = 0.0

    def reset(self, placements: dict[str, tuple[NDArray, float]], settle: bool = True) -> None:
        """Robot home, gripper open, objects at ``{name: (base position, yaw)}``, then settle."""
        mujoco.mj_resetData(self.model, self.data)
        self.reset_robot()
        for name, (pos, yaw) in placements.items():
            self.set_object_pose(name, pos, yaw)
        mujoco.mj_forward(self.model, self.data)
        if self.challenge is not None:
            self.challenge.reset()
        if settle:
            self.settle()
        self.time_steps = 0
        self._relight_due = True

    def settle(self) -> None:
        """Free physics for ``settle_seconds`` with the servos holding, so objects come to rest."""
        for _ in range(int(self.config.settle_seconds * self.config.control_hz)):
            self._physics()

    def get_state(self) -> dict[str, NDArray[np.float64]]:
        """A copy of everything needed to put the simulation back exactly as it is now."""
        d = self.data
        return {"qpos": d.qpos.copy(), "qvel": d.qvel.copy(), "ctrl": d.ctrl.copy(),
                "act": d.act.copy(), "time": np.array([d.time])}

    def set_state(self, state: dict[str, NDArray[np.float64]]) -> None:
        d = self.data
        d.qpos[:], d.qvel[:], d.ctrl[:] = state["qpos"], state["qvel"], state["ctrl"]
        if d.act.size:
            d.act[:] = state["act"]
        d.time = float(state["time"][0])
        mujoco.mj_forward(self.model, d)

    def object_state(self) -> dict[str, dict[str, list[float]]]:
        """Object poses as plain lists: what a recorded episode stores as its scene state."""
        return {n: {"position": p.position.tolist(), "quat": p.quat.tolist()}
                for n, p in self.object_poses().items()}

    def pose_objects(self, objects: dict[str, dict[str, list[float]]]) -> None:
        """Place objects at recorded poses (robot untouched) without stepping physics."""
        for name, pose in objects.items():
            if name in self._obj_qadr:
                self.set_object_pose(name, pose["position"], quat=np.asarray(pose["quat"], float))
        mujoco.mj_forward(self.model, self.data)

    # --- the World interface -------------------------------------------------------------------

    @property
    def cameras(self) -> tuple[str, ...]:
        return tuple(self.camera_names)

    @property
    def workspace(self) -> Workspace:
        return Workspace(self.config.workspace_min, self.config.workspace_max)

    @property
    def control_hz(self) -> float:
        return float(self.config.control_hz)

    @cached_property
    def truth(self) -> SimTruth:
        """The privileged handle: object poses, predicates, resets, depth and segmentation."""
        from tether.sim.truth import SimTruth

        return SimTruth(self)

    def robot(self) -> RobotState:
        p, q = self.tcp_pose()
        return RobotState(p, q, self.finger_width(), self.gripper_closed, self.joint_positions())

    def observe(self, cameras: Sequence[str] | None = None) -> Observation:
        """Rendered images and calibrations of ``cameras`` (all by default) and the arm's state."""
        cams = list(cameras) if cameras is not None else self.camera_names
        images = self.render(cams)
        obs = Observation(images, {c: self.calibration(c) for c in cams}, self.robot(),
                          float(self.data.time), f"{self._uid}:{next(self._frames)}")
        self.truth.remember(obs.frame_id)
        return obs

    def execute(self, actions: ArrayLike, *, record: Recording | None = None,
                on_step: Callable[[int], None] | None = None) -> Outcome:
        """Run ``actions`` open-loop; with ``record``, the rollout comes back as an episode. The
        first execute of an episode (after :meth:`reset`, :meth:`go_home` or :meth:`seed_noise`)
        drifts the light first; the pieces a closed-loop policy executes after it keep that light."""
        from tether.sim.rollout import run

        if self._relight_due:
            self.relight()
            self._relight_due = False
        return run(self, actions, record, on_step)

    def go_home(self) -> Outcome:
        """Open the gripper, then drive the joints to home along a minimum-jerk joint path at
        15 Hz (the time counts, as on a robot), and hold there briefly."""
        hz = self.config.control_hz
        start = self.joint_positions()
        steps = 0
        self._relight_due = True
        # let go first, holding the arm where it is
        hold = self.hold_action()
        hold[7] = 0.0
        for _ in range(int(round(0.3 * hz))):
            self.step(hold)
            steps += 1
        span = float(np.max(np.abs(robot.HOME_QPOS - start)))
        n = max(int(np.ceil(span / HOME_JOINT_SPEED * hz)), 1)
        s = np.arange(1, n + 1) / n
        s = 10 * s**3 - 15 * s**4 + 6 * s**5
        for si in s:
            self._step_joints(start + si * (robot.HOME_QPOS - start))
            steps += 1
        self.ik.reset(robot.HOME_QPOS)
        self.last_action = None
        for _ in range(int(round(HOME_SETTLE_S * hz))):
            self._step_joints(robot.HOME_QPOS)
            steps += 1
        return Outcome(None, steps, steps / hz)

    def _step_joints(self, q: NDArray[np.float64]) -> None:
        """One control step with joint targets (homing), gripper open."""
        self.data.ctrl[:7] = q
        self.gripper_closed = False
        self.data.ctrl[7] = robot.FINGER_OPEN
        self._physics()
        self.time_steps += 1

    # --- control -----------------------------------------------------------------------------

    def _physics(self) -> None:
        mujoco.mj_step(self.model, self.data, nstep=self.config.physics_substeps)
        if self.challenge is not None:
            self.challenge.after_step(self.dt)  # e.g. marks the sponge has wiped

    def step(self, action: NDArray[np.float64]) -> None:
        """Apply one 15 Hz action: TCP target (xyz, wxyz) and gripper (≥ 0.5 closes)."""
        a = np.asarray(action, float)
        if a.shape != (8,):
            raise SimError(f"action must have 8 values (xyz, wxyz, gripper), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise SimError(f"action contains NaN or inf: {a}")
        q = self.ik.solve(a[:3], a[3:7])
        self.data.ctrl[:7] = q
        self.gripper_closed = bool(a[7] >= 0.5)
        self.data.ctrl[7] = robot.FINGER_SQUEEZE if self.gripper_closed else robot.FINGER_OPEN
        self._physics()
        self.last_action = a
        self.time_steps += 1

    def hold_action(self) -> NDArray[np.float64]:
        """The action that keeps the robot where it was last told to be."""
        if self.last_action is not None:
            return self.last_action.copy()
        p, q = self.tcp_pose()
        return np.r_[p, q, float(self.gripper_closed)]

    # --- state -------------------------------------------------------------------------------

    def tcp_pose(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        pos = self.data.site_xpos[self._tcp].copy()
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self._tcp])
        return pos, quat

    def joint_positions(self) -> NDArray[np.float64]:
        return self.data.qpos[self._arm_qadr].copy()

    def finger_width(self) -> float:
        return float(self.data.qpos[self._finger_qadr].sum())

    def robot_state(self) -> NDArray[np.float64]:
        p, q = self.tcp_pose()
        return np.r_[self.joint_positions(), self.finger_width(), p, q]

    def object_pose(self, name: str) -> ObjectPose:
        if name not in self._obj_qadr:
            raise SimError(f"unknown object {name!r}; the scene has {', '.join(self.object_names)}")
        a = self._obj_qadr[name]
        return ObjectPose(self.data.qpos[a : a + 3].copy(), self.data.qpos[a + 3 : a + 7].copy())

    def object_poses(self) -> dict[str, ObjectPose]:
        return {n: self.object_pose(n) for n in self.object_names}

    def object_speed(self, name: str) -> float:
        d = self._obj_dadr[name]
        return float(np.linalg.norm(self.data.qvel[d : d + 3]))

    def container_floor_z(self) -> float:
        return float(self.object_pose(self.container).position[2] + BOTTOM_THICKNESS)

    def contacts_between(self, body_a: str, body_b_prefix: str) -> bool:
        """Whether any geom of body ``body_a`` touches a body whose name starts with the prefix."""
        ida = self.model.body(body_a).id
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            b1 = self.model.geom_bodyid[c.geom1]
            b2 = self.model.geom_bodyid[c.geom2]
            for x, y in ((b1, b2), (b2, b1)):
                if x == ida and self.model.body(y).name.startswith(body_b_prefix):
                    return True
        return False

    def is_grasped(self, name: str) -> bool:
        return self.contacts_between(name, "left_finger") and self.contacts_between(
            name, "right_finger"
        )

    # --- cameras -----------------------------------------------------------------------------

    def _renderer(self, cam: str) -> mujoco.Renderer:
        r = self._renderers.get(cam)
        if r is None:
            c = self.config.cameras[cam]
            r = mujoco.Renderer(self.model, c.height, c.width)
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0  # unseen behind the walls; ~25% faster
            self._renderers[cam] = r
        return r

    def render(self, cameras: list[str] | None = None,
               out: dict[str, NDArray[np.uint8]] | None = None) -> dict[str, NDArray[np.uint8]]:
        """What the cameras see: the render, with each camera's read noise and gain flicker.

        With ``out`` (camera -> a (H, W, 3) uint8 array), each image is written there instead of
        into a new array: a rollout fills its episode's frame arrays in place.
        """
        images = {}
        for cam in self.camera_names if cameras is None else cameras:
            r = self._renderer(cam)
            r.update_scene(self.data, camera=cam)
            dst = None if out is None else out[cam]
            if dst is not None and (dst.shape != (r.height, r.width, 3) or dst.dtype != np.uint8
                                    or not dst.flags.c_contiguous):
                raise SimError(f"render out[{cam!r}] must be a C-contiguous uint8 array of shape "
                               f"{(r.height, r.width, 3)}, got {dst.dtype} {dst.shape}")
            raw = self._buffers(cam, r.height, r.width).raw
            r.render(out=raw)  # the scratch frame: the sensor writes the image elsewhere
            images[cam] = self._sensor(cam, raw, dst)
        return images

    def _sensor(self, cam: str, img: NDArray[np.uint8],
                dst: NDArray[np.uint8] | None = None) -> NDArray[np.uint8]:
        """The render through the camera's sensor: round(gain * pixel + N(0, read_noise)), saturated.

        OpenCV does the per-pixel work (5x numpy's time for a 640x480 frame); its generator is
        seeded from the world's camera generator each frame, so frames stay reproducible.
        """
        c = self.config.cameras[cam]
        if dst is None:
            dst = np.empty_like(img)
        if c.read_noise <= 0 and c.gain_jitter <= 0:
            np.copyto(dst, img)
            return dst
        rng = self._camera_rng
        g = 1.0 + c.gain_jitter * float(np.clip(rng.standard_normal(), -3, 3))
        h, w, ch = img.shape
        flat = img.reshape(h, w * ch)  # one channel: cv2 draws noise for every value
        buf = self._buffers(cam, h, w)  # no fresh 4 MB arrays per frame
        noise, scaled = buf.noise, buf.scaled
        if c.read_noise > 0:
            cv2.setRNGSeed(int(rng.integers(2**31 - 1)))
            cv2.randn(noise, 0.0, float(c.read_noise))
        else:
            noise.fill(0.0)
        cv2.multiply(flat, g, dst=scaled, dtype=cv2.CV_32F)
        cv2.add(scaled, noise, dst=dst.reshape(h, w * ch), dtype=cv2.CV_8U)
        return dst

    def _buffers(self, cam: str, height: int, width: int) -> _Scratch:
        buf = self._scratch.get(cam)
        if buf is None or buf.raw.shape[:2] != (height, width):
            buf = self._scratch[cam] = _Scratch.of(height, width)
        return buf

    def seed_noise(self, seed: int | Sequence[int]) -> None:
        """Restart the camera noise and the light's drift from ``seed``, lights included: an
        episode seeded so looks the same whatever this world rendered before (trials and demos on
        any Ray worker give the sequential run's)."""
        self._camera_rng = np.random.default_rng(seed)
        self.relight()
        self._relight_due = True  # the episode's execute draws once more, as every seeded trial did

    def relight(self) -> None:
        """A small random drift of the room's lights (``[lighting]``): brightness and direction."""
        li = self.config.lighting
        if li.intensity_jitter <= 0 and li.direction_jitter_deg <= 0:
            return
        rng = self._camera_rng
        diffuse, direction, ambient, head = self._light_base
        m = self.model
        for i in range(m.nlight):
            k = 1.0 + li.intensity_jitter * float(np.clip(rng.standard_normal(), -3, 3))
            m.light_diffuse[i] = diffuse[i] * k
            axis = rng.standard_normal(3)
            turn = np.deg2rad(li.direction_jitter_deg) * float(np.clip(rng.standard_normal(), -3, 3))
            d = rotations.quat_to_matrix(rotations.axis_angle_quat(axis, turn)) @ direction[i]
            m.light_dir[i] = d / np.linalg.norm(d)
        k = 1.0 + li.intensity_jitter * float(np.clip(rng.standard_normal(), -3, 3))
        m.vis.headlight.ambient[:] = ambient * k
        m.vis.headlight.diffuse[:] = head * k
        mujoco.mj_camlight(m, self.data)  # the lights' world directions, for the very next render

    def render_depth(self, cam: str) -> NDArray[np.float32]:
        r = self._renderer(cam)
        r.enable_depth_rendering()
        try:
            r.update_scene(self.data, camera=cam)
            return r.render().copy()
        finally:
            r.disable_depth_rendering()

    def render_segmentation(self, cam: str) -> NDArray[np.int32]:
        """Per-pixel geom ids (-1 for background)."""
        r = self._renderer(cam)
        r.enable_segmentation_rendering()
        try:
            r.update_scene(self.data, camera=cam)
            seg = r.render().copy()
        finally:
            r.disable_segmentation_rendering()
        ids = seg[..., 0].astype(np.int32)
        ids[seg[..., 1] != int(mujoco.mjtObj.mjOBJ_GEOM)] = -1
        return ids

    def calibration(self, cam: str) -> CameraCalibration:
        """OpenCV-convention calibration; the wrist camera's pose is its current one."""
        if cam not in self.config.cameras:
            raise SimError(f"unknown camera {cam!r}")
        c = self.config.cameras[cam]
        cid = self.model.camera(cam).id
        T = np.eye(4)
        T[:3, :3] = self.data.cam_xmat[cid].reshape(3, 3) @ _MJ_TO_CV
        T[:3, 3] = self.data.cam_xpos[cid]
        fovy = float(self.model.cam_fovy[cid])
        return CameraCalibration(cam, intrinsics_from_fovy(fovy, c.width, c.height), T, c.width,
                                 c.height)

    def calibrations(self) -> dict[str, CameraCalibration]:
        return {c: self.calibration(c) for c in self.camera_names}
