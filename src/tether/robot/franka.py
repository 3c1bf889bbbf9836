"""``FrankaWorld``: a Franka arm (through franky, i.e. libfranka) and calibrated cameras as a
:class:`tether.world.World`.

A plan is streamed at the cell's control rate: each 15 Hz action becomes the next reference (pose
and feed-forward twist) of franky's Cartesian impedance tracking controller, with a nullspace pull
towards the home posture so the elbow stays where the plan's IK check assumed. The loop is paced on
the robot's clock, so a slow simulator slows the plan down instead of skipping targets. Before
anything moves the plan must pass the cell's checks (workspace, linear and angular speed, distance
from the arm, predicted joint margins); while it moves, a reflex or any other fault the arm reports,
or a joint closing in on its limit, stops the arm where it is and the outcome is marked aborted. The
gripper is left as it was, so a held object is not dropped.
"""

from __future__ import annotations

import contextlib
import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tether.episode import Episode
from tether.errors import ConfigError
from tether.geometry import CameraCalibration
from tether.robot.config import CellConfig
from tether.robot.safety import JointGuard, check_plan, plan_speed_problem
from tether.rotations import matrix_to_quat, quat_to_matrix, to_rotation
from tether.world import (
    Observation,
    Outcome,
    Recording,
    RobotState,
    Workspace,
    WorldError,
    check_actions,
)

FloatArray = NDArray[np.float64]

IMPEDANCE_STIFFNESS = (2000.0, 150.0)  # N/m and Nm/rad of the Cartesian impedance
SETTLE_TIME = 0.5  # s (robot clock) the last target is held before the controller stops
POSTURE_STIFFNESS = 10.0  # Nm/rad of the nullspace pull towards the home joints
GRIPPER_WAIT_S = 5.0  # s the gripper may take to finish a command before the next one is sent
CLOCK_STALL_S = 5.0  # s of wall time without robot-clock progress that count as a lost connection


def pose_matrix(position: ArrayLike, quat_wxyz: ArrayLike) -> FloatArray:
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(quat_wxyz)
    T[:3, 3] = np.asarray(position, dtype=np.float64)
    return T


def _angle(tcp: FloatArray, target: FloatArray) -> float:
    return float((to_rotation(target[3:7]).inv() * to_rotation(matrix_to_quat(tcp[:3, :3]))).magnitude())


@dataclass
class Tracking:
    """How closely the arm followed the plan: at each tick, where the TCP was against the target
    it had been sent one tick earlier, and where it settled against the last target."""

    position_error: list[float] = field(default_factory=list)  # m
    rotation_error: list[float] = field(default_factory=list)  # rad
    final_position_error: float = float("nan")
    final_rotation_error: float = float("nan")
    late_ticks: int = 0  # ticks that started after their deadline (slow cameras, busy host)

    def add(self, tcp: FloatArray, target: FloatArray) -> None:
        self.position_error.append(float(np.linalg.norm(tcp[:3, 3] - target[:3])))
        self.rotation_error.append(_angle(tcp, target))

    def settled(self, tcp: FloatArray, target: FloatArray) -> None:
        self.final_position_error = float(np.linalg.norm(tcp[:3, 3] - target[:3]))
        self.final_rotation_error = _angle(tcp, target)

    def summary(self) -> dict[str, float]:
        p = np.asarray(self.position_error) * 1000
        r = np.degrees(np.asarray(self.rotation_error))
        return {
            "ticks": int(p.size),
            "mean_mm": float(p.mean()) if p.size else float("nan"),
            "p95_mm": float(np.percentile(p, 95)) if p.size else float("nan"),
            "max_mm": float(p.max()) if p.size else float("nan"),
            "mean_deg": float(r.mean()) if r.size else float("nan"),
            "max_deg": float(r.max()) if r.size else float("nan"),
            "final_mm": float(self.final_position_error * 1000),
            "final_deg": float(np.degrees(self.final_rotation_error)),
            "late_ticks": self.late_ticks,
        }


class FrankaWorld:
    """A real (or franky-sim) Franka cell. Not thread-safe."""

    def __init__(
        self,
        cell: CellConfig,
        *,
        rig: Any = None,
        calibrations: dict[str, CameraCalibration] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        import franky

        self._franky = franky
        self.cell = cell
        self._log = log or (lambda _m: None)
        rc = cell.robot
        realtime = franky.RealtimeConfig.Enforce if rc.realtime else franky.RealtimeConfig.Ignore
        try:
            self._robot = franky.Robot(
                rc.ip, relative_dynamics_factor=rc.dynamics_factor, realtime_config=realtime
            )
        except Exception as exc:  # franky raises its own NetworkException/RealtimeException types
            raise WorldError(f"cannot connect to the Franka at {rc.ip}: {exc}") from exc
        if self._robot.has_errors:
            self._robot.recover_from_errors()
        self._robot.set_collision_behavior(list(rc.collision_torque), list(rc.collision_force))
        self._gripper = franky.Gripper(rc.ip) if rc.gripper is not None else None
        self._gripper_closed = False
        self._gripper_pending: Any = None  # the future of the last asynchronous gripper command
        self._guard = JointGuard(rc.joint_limits, rc.joint_margin)
        self._rig = rig
        self._calibrations = dict(calibrations or {})
        self._frames = itertools.count()
        self.last_tracking: Tracking | None = None
        self.controller_sessions = 0  # impedance controllers started (one per plan or stream)

    # --- World properties --------------------------------------------------------------------

    @property
    def cameras(self) -> tuple[str, ...]:
        return tuple(self._rig.names) if self._rig is not None else ()

    @property
    def workspace(self) -> Workspace:
        return self.cell.workspace

    @property
    def control_hz(self) -> float:
        return float(self.cell.control_hz)

    @property
    def robot(self) -> Any:
        """The franky robot (for tools such as ``tether robot check``)."""
        return self._robot

    @property
    def gripper(self) -> Any:
        return self._gripper

    # --- state -------------------------------------------------------------------------------

    def clock(self) -> float:
        """Seconds on the robot's clock (1 kHz state messages)."""
        return float(self._robot.state.time.to_sec())

    def tcp_matrix(self) -> FloatArray:
        return np.asarray(self._robot.current_cartesian_state.pose.end_effector_pose.matrix, dtype=np.float64)

    def joint_positions(self) -> FloatArray:
        return np.asarray(self._robot.current_joint_positions, dtype=np.float64).reshape(7)

    def robot_state(self) -> RobotState:
        return self._robot_state()[0]

    def _robot_state(self) -> tuple[RobotState, float]:
        """Proprioception and the robot-clock time, from one state read."""
        s = self._robot.state
        T = np.asarray(s.O_T_EE.matrix, dtype=np.float64)
        width = float(self._gripper.width) if self._gripper is not None else 0.0
        st = RobotState(
            tcp_position=T[:3, 3].copy(),
            tcp_quat=matrix_to_quat(T[:3, :3]),
            gripper_width=width,
            gripper_closed=self._gripper_closed,
            joint_positions=np.asarray(s.q, dtype=np.float64).reshape(7),
        )
        return st, float(s.time.to_sec())

    def calibrations(self) -> dict[str, CameraCalibration]:
        return dict(self._calibrations)

    def factory_intrinsics(self) -> dict[str, FloatArray]:
        """K of every camera that reports one itself (RealSense), for calibrating extrinsics."""
        if self._rig is None:
            return {}
        out = {}
        for c in self.cameras:
            K = self._rig.camera(c).factory_intrinsics()
            if K is not None:
                out[c] = np.asarray(K, float)
        return out

    def observe(self, cameras: Sequence[str] | None = None) -> Observation:
        names = list(cameras) if cameras is not None else list(self.cameras)
        unknown = [c for c in names if c not in self.cameras]
        if unknown:
            raise WorldError(
                f"unknown camera {unknown[0]!r}; this cell has {', '.join(self.cameras) or 'none'}"
            )
        images: dict[str, NDArray[np.uint8]] = {}
        if names:
            images = dict(self._rig.capture(names).images)
        calib = {c: self._calibrations[c] for c in names if c in self._calibrations}
        robot, now = self._robot_state()
        return Observation(
            images=images,
            calibrations=calib,
            robot=robot,
            timestamp=now,
            frame_id=f"franka-{next(self._frames)}",
        )

    # --- safety ------------------------------------------------------------------------------

    def predicted_joints(self, actions: FloatArray, iterations: int = 30) -> FloatArray:
        """Joint positions the arm would pass through, by damped least-squares IK on the arm's own
        kinematic model from the current configuration (one solve per action, warm-started)."""
        f = self._franky
        state = self._robot.state
        model = self._robot.model
        q = self.joint_positions()
        out = np.empty((len(actions), 7))
        for i, a in enumerate(actions):
            target = pose_matrix(a[:3], a[3:7])
            for _ in range(iterations):
                T = np.asarray(model.pose(f.Frame.EndEffector, q, state.F_T_EE, state.EE_T_K).matrix)
                dp = target[:3, 3] - T[:3, 3]
                dr = (
                    to_rotation(matrix_to_quat(target[:3, :3])) * to_rotation(matrix_to_quat(T[:3, :3])).inv()
                ).as_rotvec()
                err = np.r_[dp, dr]
                if np.linalg.norm(dp) < 1e-5 and np.linalg.norm(dr) < 1e-4:
                    break
                J = np.asarray(model.zero_jacobian(f.Frame.EndEffector, q, state.F_T_EE, state.EE_T_K))
                q = q + J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), err)
            out[i] = q
        return out

    def check(self, actions: ArrayLike) -> FloatArray:
        """Every check a plan must pass before the arm moves; raises :class:`WorldError` naming the
        first problem, returns the actions as an array otherwise."""
        if self._robot.has_errors:
            raise WorldError(
                "the arm reports errors from an earlier fault; call go_home() (which "
                "recovers) once the cause is cleared"
            )
        T = self.tcp_matrix()
        try:
            a, why = check_plan(actions, self.workspace, self.control_hz, self.cell.limits, T[:3, 3])
        except WorldError as exc:  # shape, NaN, workspace
            raise WorldError(f"plan refused before any motion: {exc}") from exc
        if why is None:
            q = self.predicted_joints(a)
            for i, qi in enumerate(q):
                why = self._guard.problem(qi, what=f"plan step {i}: ")
                if why:
                    break
        if why is not None:
            raise WorldError(f"plan refused before any motion: {why}")
        return a

    # --- motion ------------------------------------------------------------------------------

    def _affine(self, action: FloatArray) -> Any:
        return self._franky.Affine(pose_matrix(action[:3], action[3:7]))

    def _gripper_idle(self, timeout: float = GRIPPER_WAIT_S) -> None:
        """Wait for the last asynchronous gripper command to finish: the gripper takes one
        command at a time (a second one sent while the first runs can leave both unanswered)."""
        pending, self._gripper_pending = self._gripper_pending, None
        if pending is not None and not pending.wait(timeout):
            self._log(f"the gripper did not finish its last command within {timeout:.0f} s")

    def _command_gripper(self, close: bool) -> None:
        if self._gripper is None or close == self._gripper_closed:
            return
        g = self.cell.robot.gripper
        assert g is not None
        self._gripper_idle()
        if close:
            self._gripper_pending = self._gripper.grasp_async(
                g.grasp_width,
                g.speed,
                g.grasp_force,
                epsilon_inner=g.epsilon_inner,
                epsilon_outer=g.epsilon_outer,
            )
        else:
            self._gripper_pending = self._gripper.move_async(g.open_width, g.speed)
        self._gripper_closed = close

    def _halt(self) -> None:
        """Stop whatever motion runs and swallow the exception the stop itself raises."""
        f = self._franky
        try:
            if self._robot.is_in_control:
                self._robot.stop()
        except Exception as exc:  # a robot in reflex refuses the stop command; it is halted already
            self._log(f"stop: {exc}")
        errors = (f.ControlException, f.CommandException, f.InvalidOperationException, RuntimeError)
        with contextlib.suppress(*errors):
            self._robot.join_motion(timeout=2.0)

    def _fault(self, exc: BaseException) -> str:
        return f"the arm stopped: {type(exc).__name__}: {exc}"

    def _faults(self) -> tuple[type[BaseException], ...]:
        f = self._franky
        return (f.ControlException, f.CommandException, f.NetworkException, f.InvalidOperationException,
                RuntimeError)

    def execute(
        self,
        actions: ArrayLike,
        *,
        record: Recording | None = None,
        on_step: Callable[[int], None] | None = None,
    ) -> Outcome:
        """Run a plan through one controller session. A plan that fails a check is refused before
        any motion: the outcome is aborted with no step taken, as in the simulator."""
        try:
            a = self.check(actions)
        except WorldError as exc:
            self._log(str(exc))
            return Outcome(None, 0, 0.0, aborted=True, reason=str(exc))
        frames: dict[str, list[NDArray[np.uint8]]] = {c: [] for c in self.cameras}
        states: list[FloatArray] = []
        rows: list[FloatArray] = []
        calib = self.calibrations() if record else {}

        def observe() -> None:
            if record is not None:
                obs = self.observe()
                for c, img in obs.images.items():
                    frames[c].append(img)
                states.append(obs.robot.vector())

        ctl = _Controller(self)
        reason = ctl.start()
        if reason is None:
            for i, act in enumerate(a):
                observe()
                rows.append(act)
                reason = ctl.send(act, a[i + 1] if i + 1 < len(a) else act)
                if reason is None and on_step is not None:
                    on_step(i)
                reason = reason or ctl.wait()
                if reason is not None:
                    break
            else:
                reason = ctl.finish(a[-1])
        ctl.stop(reason)
        self.last_tracking = ctl.track
        episode = None
        if record is not None:
            observe()
            rows.append(self.robot_state().hold_action() if reason or not rows else rows[-1])
            meta = {
                **dict(record.metadata),
                "world": "franka",
                "robot": self.cell.robot.model,
                "tracking": ctl.track.summary(),
                "aborted": reason is not None,
            }
            if reason:
                meta["abort_reason"] = reason
            episode = Episode(
                task=record.task,
                instruction=record.instruction,
                fps=int(self.control_hz),
                frames={c: np.stack(v) for c, v in frames.items()},
                actions=np.array(rows),
                state=np.array(states),
                calibration=calib,
                success=False,
                metadata=meta,
            )
        return Outcome(episode=episode, steps=ctl.steps, seconds=ctl.seconds, aborted=reason is not None,
                       reason=reason)

    def stream(self) -> FrankaStream:
        """A controller session fed one target per tick (teleoperation); see :class:`FrankaStream`."""
        if self._robot.has_errors:
            raise WorldError("the arm reports errors from an earlier fault; call go_home() (which "
                             "recovers) once the cause is cleared")
        return FrankaStream(self)

    def recover(self) -> bool:
        """Clear the arm's error state (after a reflex) so it accepts motions again."""
        return bool(self._robot.recover_from_errors())

    def go_home(self) -> Outcome:
        f = self._franky
        t0 = self.clock()
        self._halt()
        try:
            if self._robot.has_errors:
                self.recover()
            self._command_gripper(False)
            self._gripper_idle()  # open before the arm moves, so nothing held is carried home
            g = self.cell.robot.gripper
            if (self._gripper is not None and g is not None
                    and float(self._gripper.width) < g.open_width - 0.005):
                self._gripper.move(g.open_width, g.speed)  # however it was left (another program, Desk)
            self._robot.move(f.JointMotion(list(self.cell.robot.home)))
        except self._faults() as exc:
            reason = self._fault(exc)
            self._halt()
            return Outcome(None, 0, self.clock() - t0, aborted=True, reason=reason)
        self.settle()
        return Outcome(None, 1, self.clock() - t0)

    def settle(self, speed: float = 2e-3, timeout: float = 2.0) -> bool:
        """Wait (robot clock) until every joint moves slower than ``speed`` rad/s for 50 ms."""
        end = self.clock() + timeout
        still_since = None
        last, since = self.clock(), time.monotonic()
        while (now := self.clock()) < end:
            if now != last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since > CLOCK_STALL_S:
                return False
            if float(np.abs(self._robot.current_joint_velocities).max()) < speed:
                still_since = now if still_since is None else still_since
                if now - still_since >= 0.05:
                    return True
            else:
                still_since = None
            time.sleep(0.01)
        return False

    def close(self) -> None:
        if self._rig is not None:
            self._rig.close()
            self._rig = None

    def __enter__(self) -> FrankaWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_franka_world(
    cell: CellConfig,
    *,
    log: Callable[[str], None] | None = None,
    cameras: bool = True,
    undistort: bool = True,
) -> FrankaWorld:
    """The world a cell file describes: arm, gripper, cameras and their calibration.

    This is the factory ``tether play --world franka`` uses. Cameras whose cell entry asks for
    factory intrinsics get them from the device, with the extrinsics from the calibration file.
    Cameras whose calibration has lens distortion deliver undistorted frames (the method's cameras
    are pinholes), unless ``undistort=False`` (calibration itself wants the raw frames).
    """
    from tether.calibration.files import load_calibrations, load_distortion
    from tether.robot.cameras import CameraRig

    calibs: dict[str, CameraCalibration] = {}
    distortion: dict[str, FloatArray] = {}
    if cell.calibration is not None and cell.calibration.is_file():
        calibs = load_calibrations(cell.calibration)
        distortion = load_distortion(cell.calibration) if undistort else {}
    elif cell.calibration is not None and log is not None:
        log(f"no calibration file at {cell.calibration} yet: observations carry no calibration")
    for cam, cal in calibs.items():
        want = cell.cameras.get(cam)
        if want is not None and (cal.width, cal.height) != (want.width, want.height):
            raise ConfigError(f"cameras.{cam}: the calibration in {cell.calibration} is for "
                              f"{cal.width}x{cal.height} frames, the cell asks for "
                              f"{want.width}x{want.height}; calibrate again at this resolution")
    rig = CameraRig.from_cell(cell) if cameras else None
    try:
        if rig is not None:
            calibs = rig.merge_calibrations(calibs)
            for cam, d in distortion.items():
                if cam in calibs:
                    rig.undistort(cam, calibs[cam].K, d)
        return FrankaWorld(cell, rig=rig, calibrations=calibs, log=log)
    except Exception:
        if rig is not None:
            rig.close()
        raise


class _Controller:
    """One Cartesian impedance tracking session: started once at the arm's pose, fed one target
    per tick, paced on the robot's clock (a slow simulator slows the plan instead of skipping
    targets), and checked for faults and joint limits after every tick."""

    def __init__(self, world: FrankaWorld) -> None:
        self.world = world
        self.f = world._franky
        self.robot = world._robot
        self.dt = 1.0 / world.control_hz
        self.track = Tracking()
        self.steps = 0
        self.t0 = world.clock()
        self.motion: Any = None
        self.last: FloatArray | None = None

    @property
    def seconds(self) -> float:
        return self.world.clock() - self.t0

    def start(self) -> str | None:
        f, w = self.f, self.world
        kt, kr = IMPEDANCE_STIFFNESS
        limits = w.cell.robot.joint_limits
        m = w.cell.robot.joint_margin / 2
        try:
            self.motion = f.CartesianImpedanceTrackingMotion(
                translational_stiffness=kt,
                rotational_stiffness=kr,
                posture_task=f.PostureTask(np.asarray(w.cell.robot.home, float), POSTURE_STIFFNESS),
                lower_joint_limits=limits[:, 0] + m,
                upper_joint_limits=limits[:, 1] - m,
                # push back only between the plan check's margin and the guard's half margin: a
                # plan allowed near a limit is not fought by the controller (the default 0.1 rad
                # zone reached past the margin, and a warped plan diverged there on franky-sim)
                joint_limit_activation_distance=m,
            )
            self.motion.set_reference(f.CartesianReference(target=f.Affine(w.tcp_matrix())))
            self.robot.move(self.motion, asynchronous=True)
        except w._faults() as exc:
            return w._fault(exc)
        w.controller_sessions += 1
        self.t0 = w.clock()
        return None

    def send(self, act: FloatArray, nxt: FloatArray | None = None) -> str | None:
        """Make ``act`` the reference, with the feed-forward velocity towards ``nxt`` (a plan's
        next action) or from the last target (a stream), and command the gripper."""
        f, w = self.f, self.world
        if nxt is not None:
            v = (nxt[:3] - act[:3]) / self.dt
        else:
            v = (act[:3] - (self.last if self.last is not None else act)[:3]) / self.dt
        try:
            self.motion.set_reference(f.CartesianReference(w._affine(act), f.Twist(v, np.zeros(3))))
            w._command_gripper(bool(act[7] >= 0.5))
        except w._faults() as exc:
            return w._fault(exc)
        self.last = act
        self.steps += 1
        return None

    def _hold_until(self, deadline: float) -> None:
        """Poll the motion until the robot clock reaches ``deadline``; a robot clock that stops
        (no state from the arm) is a network fault, not a reason to wait forever."""
        w = self.world
        last, since = w.clock(), time.monotonic()
        # the robot's clock runs at most as fast as the wall's: sleeping what is left of it never
        # oversleeps, and reads the arm's state (not free: ~0.1 ms, more on a busy host) rarely
        while (left := deadline - (now := w.clock())) > 0:
            if now != last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since > CLOCK_STALL_S:
                raise self.f.NetworkException(
                    f"the robot's clock stood still for {CLOCK_STALL_S:.0f} s (no state from the arm)")
            time.sleep(max(left, 0.001))
        self.robot.poll_motion()
        if self.robot.has_errors:
            raise self.f.ControlException("the arm reports errors")

    def wait(self) -> str | None:
        """Wait for this tick's deadline; a reason if the arm faulted or a joint came too close to
        its limit (otherwise the tracking error is recorded)."""
        w = self.world
        deadline = self.t0 + self.steps * self.dt
        try:
            if w.clock() > deadline:
                self.track.late_ticks += 1
            self._hold_until(deadline)
        except w._faults() as exc:
            return w._fault(exc)
        why = w._guard.problem(w.joint_positions(), measured=True, what=f"step {self.steps - 1}: ")
        if why:
            return f"stopped: {why}"
        if self.last is not None:
            self.track.add(w.tcp_matrix(), self.last)
        return None

    def finish(self, last: FloatArray) -> str | None:
        """Hold the last target for :data:`SETTLE_TIME` and record where the arm settled."""
        w = self.world
        try:
            self._hold_until(w.clock() + SETTLE_TIME)
        except w._faults() as exc:
            return w._fault(exc)
        self.track.settled(w.tcp_matrix(), last)
        return None

    def stop(self, reason: str | None) -> None:
        self.world._halt()
        if reason is not None:
            self.world._log(reason)


class FrankaStream:
    """Teleoperation's control path: one controller session fed a new target every tick.

    ``send`` checks the target (finite, inside the workspace, within the speed limits of the last
    one), makes it the reference and returns at the tick's deadline on the robot's clock. Once the
    arm faults, a joint nears its limit or a target is refused, the arm is halted where it is and
    every later ``send`` returns the same reason; ``close`` halts and reports the outcome.
    """

    def __init__(self, world: FrankaWorld) -> None:
        self.world = world
        self._ctl = _Controller(world)
        self.reason: str | None = self._ctl.start()
        self._closed = False
        if self.reason is not None:
            self._ctl.stop(self.reason)

    def _refusal(self, action: FloatArray) -> str | None:
        w = self.world
        try:
            check_actions(action[None], w.workspace)
        except WorldError as exc:
            return f"target refused: {exc}"
        prev = self._ctl.last if self._ctl.last is not None else w.robot_state().hold_action()
        why = plan_speed_problem(np.vstack([prev, action]), w.control_hz, w.cell.limits)
        return f"target refused: {why}" if why else None

    def send(self, action: ArrayLike) -> str | None:
        """Track ``action`` for one tick; None while the stream runs, the reason once it stopped."""
        if self._closed:
            return self.reason or "the stream is closed"
        if self.reason is not None:
            return self.reason
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (8,):
            raise WorldError(f"a streamed action has 8 values (xyz, wxyz, gripper), got shape {a.shape}")
        why = self._refusal(a) or self._ctl.send(a) or self._ctl.wait()
        if why is not None:
            self.reason = why
            self._ctl.stop(why)
        return self.reason

    @property
    def steps(self) -> int:
        return self._ctl.steps

    @property
    def tracking(self) -> Tracking:
        return self._ctl.track

    def close(self) -> Outcome:
        if not self._closed:
            self._closed = True
            if self.reason is None:
                self._ctl.stop(None)
            self.world.last_tracking = self._ctl.track
        return Outcome(None, self._ctl.steps, self._ctl.seconds, aborted=self.reason is not None,
                       reason=self.reason)

    def __enter__(self) -> FrankaStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
