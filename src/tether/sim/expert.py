"""A scripted expert that demonstrates the six play tasks with human-like variety.

The expert reads the initial scene from the simulator (it is privileged, like a teleoperator who
can see), lays out task keyframes (pre-grasp, grasp, lift, carry, place, release, retreat) and
turns them into a 15 Hz TCP trajectory. Each demo draws its own approach distance and height,
grasp offset and yaw, carry height, speed and small waypoint noise, so no two demos are alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tether import rotations
from tether.sim import robot
from tether.sim.ik import TcpIK
from tether.sim.layout import LEVEL_YAW_OFFSET, footprint, level_corridor_gap, sample_free_xy
from tether.sim.scene import WALL_THICKNESS
from tether.sim.tasks import get_task
from tether.sim.world import SimWorld

OPEN, CLOSED = 0.0, 1.0
# Level grasps start from a level hand here, in free space between table and shelf.
LEVEL_READY = np.array([0.50, 0.20, 0.30])
TURN_POS = np.array([0.42, 0.10, 0.36])
# Half-way orientation of the half turn from fingers-down (home) to level: left to slerp, the
# turn's direction is a rounding accident, and one direction drives the IK onto joint limits.
TURN_MID = np.array([0.5, np.sqrt(0.5), 0.5, 0.0])
# Plan-time kinematic check: the world's differential IK follows a plan faithfully only while it
# stays on one smooth branch, off the joint limits and within reach (see ``check_plan``).
MAX_JOINT_STEP = 0.25  # rad per control step; more is a branch flip
MAX_TCP_ERROR = 0.003  # m between commanded and reached TCP position
MIN_LIMIT_MARGIN = 0.01  # rad from any joint limit
PLAN_TRIES = 5
# A rim pinch takes the container's wall this far (deg, counter-clockwise seen from above) round
# from the wall facing the robot base: pinching the facing wall tilts the hand away from the
# base, which folds the elbow and drives the wrist (joint 6) onto its limit when the container
# is near. Clockwise offsets or smaller ones swing the elbow (joints 1/3) mid-carry.
RIM_SIDE_OFFSET = (50.0, 80.0)  # picked from the table
RIM_SIDE_OFFSET_SHELF = (0.0, 10.0)  # picked from the shelf: near the facing wall (posts, fruit)


def orientation(yaw: float, pitch: float, roll: float = 0.0) -> NDArray[np.float64]:
    """wxyz quaternion of R_z(yaw) R_y(pitch) R_z(roll). pitch=π points the fingers down."""
    return rotations.euler_quat("ZYZ", [yaw, pitch, roll])


def top_down(yaw: float) -> NDArray[np.float64]:
    return orientation(yaw, np.pi, np.pi)


def horizontal(yaw: float, tilt_down: float = 0.0) -> NDArray[np.float64]:
    """Fingers pointing along ``yaw`` in the horizontal plane, tilted down by ``tilt_down``."""
    return orientation(yaw, np.pi / 2 + tilt_down, 0.0)


def approach_axis(quat: NDArray[np.float64]) -> NDArray[np.float64]:
    return rotations.up_axis(quat)


@dataclass
class Keyframe:
    pos: NDArray[np.float64]
    quat: NDArray[np.float64]
    gripper: float
    hold: float = 0.0  # seconds to stay here after arriving


@dataclass
class ExpertStyle:
    """The per-demo choices that make demonstrations vary."""

    speed: float  # m/s along straight segments
    approach: float  # pre-grasp stand-off (m)
    carry_lift: float  # extra height while carrying (m)
    grasp_dz: float  # grasp height offset (m)
    yaw_noise: float  # rad
    waypoint_noise: float  # m
    tilt: float  # downward tilt of horizontal grasps (rad)

    @classmethod
    def sample(cls, rng: np.random.Generator) -> ExpertStyle:
        return cls(
            speed=rng.uniform(0.18, 0.30),
            approach=rng.uniform(0.07, 0.12),
            carry_lift=rng.uniform(0.0, 0.05),
            grasp_dz=rng.uniform(-0.006, 0.006),
            yaw_noise=np.deg2rad(rng.uniform(-8, 8)),
            waypoint_noise=0.002,
            tilt=np.deg2rad(rng.uniform(5, 15)),
        )


def _min_jerk(s: NDArray[np.float64]) -> NDArray[np.float64]:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def keyframes_to_actions(
    start_pos: NDArray, start_quat: NDArray, keys: list[Keyframe], hz: float, speed: float
) -> NDArray[np.float64]:
    """Minimum-jerk position moves and slerped orientation between keyframes at ``hz``."""
    rows: list[NDArray[np.float64]] = []
    pos, quat, grip = np.asarray(start_pos, float), np.asarray(start_quat, float), OPEN
    for k in keys:
        dist = float(np.linalg.norm(k.pos - pos))
        ang = rotations.angle_between(quat, k.quat)
        duration = max(dist / speed, ang / 1.2, 0.25)
        n = max(int(np.ceil(duration * hz)), 1)
        s = _min_jerk(np.arange(1, n + 1) / n)
        quats = np.atleast_2d(rotations.slerp(quat, k.quat, s))
        for si, q in zip(s, quats, strict=True):
            p = pos + si * (k.pos - pos)
            rows.append(np.r_[p, q, grip])
        pos, quat = k.pos.copy(), quats[-1].copy()
        if k.gripper != grip:
            grip = k.gripper
        for _ in range(int(round(k.hold * hz))):
            rows.append(np.r_[pos, quat, grip])
    out = np.array(rows)
    out[:, 3:7] = rotations.continuous_signs(out[:, 3:7])
    return out


@dataclass
class PlanCheck:
    """How closely the world's IK can follow a plan (worst step over the whole plan)."""

    joint_step: float  # rad
    tcp_error: float  # m
    limit_margin: float  # rad

    @property
    def ok(self) -> bool:
        return (self.joint_step <= MAX_JOINT_STEP and self.tcp_error <= MAX_TCP_ERROR
                and self.limit_margin >= MIN_LIMIT_MARGIN)

    @property
    def badness(self) -> float:
        """Summed relative excess over the thresholds, to keep the least bad of failed plans."""
        return (max(self.joint_step / MAX_JOINT_STEP - 1.0, 0.0)
                + max(self.tcp_error / MAX_TCP_ERROR - 1.0, 0.0)
                + max(1.0 - self.limit_margin / MIN_LIMIT_MARGIN, 0.0))


def check_plan(actions: NDArray[np.float64], q0: NDArray[np.float64],
               ik: TcpIK | None = None) -> PlanCheck:
    """Run ``actions`` through an IK warm-started at ``q0``, as the world does, and grade it.

    The world solves one IK step per action from its previous solution, so a plan that is fine
    in Cartesian space can still flip branch, stall on a limit or lag its target; this finds out
    before the demo is recorded (about 0.1 ms per row).
    """
    ik = TcpIK() if ik is None else ik
    ik.reset(q0)
    lo, hi = robot.JOINT_LIMITS[:, 0], robot.JOINT_LIMITS[:, 1]
    prev = ik.q
    step, err, margin = 0.0, 0.0, np.inf
    for a in actions:
        q = ik.solve(a[:3], a[3:7])
        pos, _ = ik.tcp_pose()
        step = max(step, float(np.abs(q - prev).max()))
        err = max(err, float(np.linalg.norm(pos - a[:3])))
        margin = min(margin, float(np.minimum(q - lo, hi - q).min()))
        prev = q
    return PlanCheck(step, err, margin)


class ScriptedExpert:
    """Plans a full demonstration for a task from the current scene."""

    def __init__(self, world: SimWorld, rng: np.random.Generator) -> None:
        self.world = world
        self.rng = rng
        self._ik: TcpIK | None = None  # private copy for plan checks, built on first use
        self.last_check: PlanCheck | None = None

    def _noise(self, style: ExpertStyle) -> NDArray[np.float64]:
        return self.rng.normal(0, style.waypoint_noise, 3)

    def plan(self, task_name: str) -> NDArray[np.float64]:
        """A demo for ``task_name`` that the world's IK can follow.

        Each try draws a fresh style (and spots); the first that passes ``check_plan`` wins, else
        the least bad one. Deterministic given the rng.
        """
        if self._ik is None:
            self._ik = TcpIK()
        q0 = self.world.joint_positions()
        best: tuple[PlanCheck, NDArray[np.float64]] | None = None
        for _ in range(PLAN_TRIES):
            actions = self._plan_once(task_name, ExpertStyle.sample(self.rng))
            check = check_plan(actions, q0, self._ik)
            if best is None or check.badness < best[0].badness:
                best = (check, actions)
            if check.ok:
                break
        assert best is not None
        self.last_check = best[0]
        return best[1]

    def _plan_once(self, task_name: str, style: ExpertStyle) -> NDArray[np.float64]:
        task = get_task(task_name)
        keys = getattr(self, f"_{task.role}_{task.source}_{task.target}")(style)
        p0, q0 = self.world.tcp_pose()
        hz = self.world.config.control_hz
        actions = keyframes_to_actions(p0, q0, keys, hz, style.speed)
        # settle at the end with the gripper in its final state
        tail = np.repeat(actions[-1:], int(0.4 * hz), axis=0)
        return np.vstack([actions, tail])

    # --- shared pieces ----------------------------------------------------------------------

    def _free_spot(self, surface: str, mover: str) -> NDArray[np.float64]:
        w = self.world
        others = [n for n in w.object_names if n != mover]
        occ = [(w.object_pose(n).position, footprint(w, n)) for n in others]
        region = w.config.region(surface, "fruit" if mover == w.fruit else "container")
        xy = sample_free_xy(self.rng, region, footprint(w, mover), occ, 0.03,
                            lane=surface == "shelf")
        z = 0.0 if surface == "table" else w.config.shelf.middle_z
        return np.r_[xy, z]

    def _fruit_grasp_height(self, style: ExpertStyle) -> float:
        obj = self.world.config.objects[self.world.fruit]
        body_h = obj.height * (0.78 if obj.kind == "pineapple" else 1.0)
        return float(np.clip(body_h * 0.6 + style.grasp_dz, 0.012, body_h))

    def _level_grasp_height(self, style: ExpertStyle | None) -> float:
        """Level grasps hold the fruit high: the wrist (4.5 cm radius) must clear the board."""
        obj = self.world.config.objects[self.world.fruit]
        body_h = obj.height * (0.78 if obj.kind == "pineapple" else 1.0)
        dz = 0.0 if style is None else abs(style.grasp_dz)
        return float(np.clip(body_h * 0.78 + dz, 0.012, body_h))

    def _topdown_yaw(self, style: ExpertStyle, base: float | None = None) -> float:
        y = self.rng.uniform(-np.pi / 3, np.pi / 3) if base is None else base
        return float(y + style.yaw_noise)

    def _shelf_safe_yaw(self, yaw: float, x: float) -> float:
        """Turn a top-down hand (0.19 m long across the fingers) so it stays clear of the shelf
        front when it works at ``x``; yaw is taken modulo a half turn (the hand is symmetric)."""
        yaw = float((yaw + np.pi / 2) % np.pi - np.pi / 2)
        room = self.world.config.shelf.front_x - 0.015 - x - 0.022
        s_max = float(np.clip(room / 0.095, 0.0, 1.0))
        return float(np.clip(yaw, -np.arcsin(s_max), np.arcsin(s_max)))

    # --- fruit tasks ------------------------------------------------------------------------

    def _topdown_pick(self, style: ExpertStyle, yaw: float, floor: float) -> list[Keyframe]:
        w = self.world
        f = w.object_pose(w.fruit).position
        q = top_down(yaw)
        zg = floor + self._fruit_grasp_height(style)
        hover = max(zg + style.approach + 0.06, 0.16 + floor)
        return [
            Keyframe(np.r_[f[:2], hover] + self._noise(style), q, OPEN),
            Keyframe(np.r_[f[:2], zg], q, OPEN),
            Keyframe(np.r_[f[:2], zg], q, CLOSED, hold=0.5),
            Keyframe(np.r_[f[:2], hover + style.carry_lift], q, CLOSED),
        ]

    def _topdown_place(self, style: ExpertStyle, target: NDArray, yaw: float, drop: float
                       ) -> list[Keyframe]:
        q = top_down(yaw)
        zg = target[2] + self._fruit_grasp_height(style) + drop
        hover = max(zg + style.approach + 0.04, 0.2)
        return [
            Keyframe(np.r_[target[:2], hover + style.carry_lift] + self._noise(style), q, CLOSED),
            Keyframe(np.r_[target[:2], zg], q, CLOSED),
            Keyframe(np.r_[target[:2], zg], q, OPEN, hold=0.4),
            Keyframe(np.r_[target[:2], hover], q, OPEN),
        ]

    def _level_turn(self) -> list[Keyframe]:
        """Turn the hand level in free space, always the same way round (see ``TURN_MID``)."""
        return [Keyframe(TURN_POS, TURN_MID, OPEN), Keyframe(LEVEL_READY, horizontal(0.0), OPEN)]

    def _level_yaw(self, target: NDArray, lo: float, hi: float, cap: float = np.inf) -> float:
        """The clearest level approach yaw ``bearing - [lo, hi]`` deg (at most ``cap``) to target.

        Approaching a little clockwise of the target's bearing keeps the Panda's wrist (joint 5)
        off its limit; pointing straight along the bearing needs a wrist flip it cannot make.
        """
        bearing = float(np.arctan2(target[1], target[0]))
        offs = np.deg2rad(self.rng.uniform(lo, hi) + np.arange(0.0, hi - lo + 0.1, 2.5))
        offs = np.where(offs > np.deg2rad(hi), offs - np.deg2rad(hi - lo), offs)
        yaws = [min(bearing - o, cap) for o in offs]
        # the first (random) candidate wins unless another corridor is clearer by 2 cm
        clear = [self._corridor_clearance(target, y) for y in yaws]
        best = int(np.argmax(clear))
        return yaws[0] if clear[0] > min(clear[best] - 0.02, 0.03) else yaws[best]

    def _shelf_yaw(self, target: NDArray) -> float:
        return self._level_yaw(target, 18.0, 30.0, cap=np.deg2rad(10.0))

    def _table_yaw(self, target: NDArray) -> float:
        return self._level_yaw(target, *LEVEL_YAW_OFFSET)

    def _horizontal_pick(self, style: ExpertStyle, on_shelf: bool) -> list[Keyframe]:
        w = self.world
        f = w.object_pose(w.fruit).position
        tilt = 0.0 if on_shelf else style.tilt
        yaw = self._shelf_yaw(f) if on_shelf else self._table_yaw(f)
        q = horizontal(yaw, tilt)
        a = approach_axis(q)
        flat = np.r_[a[:2], 0.0] / np.linalg.norm(a[:2])
        zg = f[2] + self._level_grasp_height(style)
        grasp = np.r_[f[:2], zg] + a * 0.004
        pre = grasp - flat * (style.approach + 0.04)
        lift = grasp + np.array([0, 0, 0.02 if on_shelf else 0.10 + style.carry_lift])
        keys = self._level_turn() + [
            Keyframe(pre + np.array([0, 0, 0.06]) + self._noise(style), q, OPEN),
            Keyframe(pre, q, OPEN),
            Keyframe(grasp, q, OPEN),
            Keyframe(grasp, q, CLOSED, hold=0.5),
            Keyframe(lift, q, CLOSED),
        ]
        if on_shelf:
            # back out along the approach until the hand is clear of the shelf front
            back = (lift[0] - (w.config.shelf.front_x - 0.10)) / max(flat[0], 0.5)
            keys.append(Keyframe(lift - flat * back, q, CLOSED))
        return keys

    def _corridor_clearance(self, target: NDArray, yaw: float, tilt: float = 0.0) -> float:
        """Free room (m) around the level hand's way in to ``target`` along ``yaw``."""
        w = self.world
        others = [n for n in w.object_names if n != w.fruit]
        return level_corridor_gap(
            target, yaw, [(w.object_pose(n).position, footprint(w, n)) for n in others],
            hand_z=target[2] + self._level_grasp_height(None), tilt=tilt,
            heights=[w.config.objects[n].height for n in others],
        )

    def _fruit_table_shelf(self, style: ExpertStyle) -> list[Keyframe]:
        w = self.world
        target = self._free_spot("shelf", w.fruit)
        keys = self._horizontal_pick(style, on_shelf=False)
        q = horizontal(self._shelf_yaw(target), 0.0)
        a = approach_axis(q)
        zg = target[2] + self._level_grasp_height(style) + 0.012
        carry_z = target[2] + self._level_grasp_height(style) + 0.05 + style.carry_lift * 0.5
        place = np.r_[target[:2], zg]
        # stand off in front of the shelf on the approach line, then slide in level
        front = w.config.shelf.front_x - 0.10
        stand = (target[0] - front) / a[0]
        keys += [
            Keyframe(np.r_[place[:2] - a[:2] * stand, carry_z] + self._noise(style), q, CLOSED),
            Keyframe(np.r_[target[:2], carry_z], q, CLOSED),
            Keyframe(place, q, CLOSED),
            Keyframe(place, q, OPEN, hold=0.4),
            Keyframe(place - a * (stand + 0.03) + np.array([0, 0, 0.02]), q, OPEN),
        ]
        return keys

    def _fruit_shelf_table(self, style: ExpertStyle) -> list[Keyframe]:
        keys = self._horizontal_pick(style, on_shelf=True)
        # a spot whose level corridor is clear of the bowl (else the clearest one seen)
        best: tuple[float, NDArray, float] | None = None
        for _ in range(60):
            spot = self._free_spot("table", self.world.fruit)
            yaw_s = self._table_yaw(spot)
            clear = self._corridor_clearance(spot, yaw_s)
            if best is None or clear > best[0]:
                best = (clear, spot, yaw_s)
            if clear > 0.03:
                break
        assert best is not None
        _, target, yaw = best
        q = horizontal(yaw, 0.0)
        a = approach_axis(q)
        zg = target[2] + self._level_grasp_height(style) + 0.01
        place = np.r_[target[:2], zg]
        keys += [
            Keyframe(place + np.array([0, 0, 0.08 + style.carry_lift]) + self._noise(style), q,
                     CLOSED),
            Keyframe(place, q, CLOSED),
            Keyframe(place, q, OPEN, hold=0.4),
            Keyframe(place - a * (style.approach + 0.03) + np.array([0, 0, 0.03]), q, OPEN),
            Keyframe(place - a * (style.approach + 0.03) + np.array([0, 0, 0.15]), q, OPEN),
        ]
        return keys

    def _fruit_table_bowl(self, style: ExpertStyle) -> list[Keyframe]:
        w = self.world
        c = w.object_pose(w.container).position
        x_max = max(w.object_pose(w.fruit).position[0], c[0])
        yaw = self._shelf_safe_yaw(self._topdown_yaw(style), x_max)
        keys = self._topdown_pick(style, yaw, floor=0.0)
        target = np.r_[c[:2] + self.rng.normal(0, 0.004, 2), w.container_floor_z()]
        return keys + self._topdown_place(style, target, yaw, drop=0.015)

    def _fruit_bowl_table(self, style: ExpertStyle) -> list[Keyframe]:
        w = self.world
        f = w.object_pose(w.fruit).position
        c = w.object_pose(w.container).position
        off = f[:2] - c[:2]
        # close the fingers across the offset so neither finger meets the bowl wall
        base = float(np.arctan2(off[1], off[0])) if np.linalg.norm(off) > 0.003 else None
        yaw = self._topdown_yaw(style, base)
        target = self._free_spot("table", w.fruit)
        yaw = self._shelf_safe_yaw(yaw, max(f[0], target[0]))
        keys = self._topdown_pick(style, yaw, floor=w.container_floor_z())
        keys[-1].pos[2] = max(keys[-1].pos[2], 0.20)
        return keys + self._topdown_place(style, target, yaw, drop=0.01)

    # --- container tasks --------------------------------------------------------------------

    def _rim_grasp(self, style: ExpertStyle, centre: NDArray, side: float
                   ) -> tuple[NDArray, NDArray]:
        """TCP pose pinching the container's wall, fingers parallel to the wall.

        The wall taken is ``side`` (rad, counter-clockwise) round from the one facing the base.
        """
        obj = self.world.config.objects[self.world.container]
        lean = float(np.arctan2(obj.radius - obj.bottom_radius, obj.height))
        phi = float(np.arctan2(centre[1], centre[0])) + np.pi + side + style.yaw_noise * 0.3
        u = np.array([np.cos(phi), np.sin(phi), 0.0])
        down = 0.022 + style.grasp_dz * 0.5
        r_at = obj.radius - down * np.sin(lean) - WALL_THICKNESS / 2
        z_at = obj.height - down * np.cos(lean)
        tcp = centre + u * r_at + np.array([0, 0, z_at])
        # the hand is symmetric under a half turn about its axis: take the roll nearer the
        # hand's present orientation, else the wrist's big turn spills into joints 1 and 3
        _, q_now = self.world.tcp_pose()
        rolls = [orientation(phi + np.pi, np.pi - lean, r) for r in (np.pi / 2, -np.pi / 2)]
        q = min(rolls, key=lambda c: rotations.angle_between(c, q_now))
        return tcp, q

    def _shelf_hand_room(self, rel: NDArray, quat: NDArray, centre: NDArray) -> float:
        """Least y room (m) between a rim-pinching hand and the shelf posts or a fruit there.

        The hand (0.2 m long across its fingers) slides in and out of the shelf along x, so its
        y extent, with the container at ``centre``, must pass inside the front posts and beside
        the fruit.
        """
        w = self.world
        rot = rotations.quat_to_matrix(quat)
        tcp = centre + rel
        body = tcp - rot[:, 2] * 0.065
        ys = [float((p + rot[:, 1] * o)[1]) for p in (tcp, body) for o in (-0.1, -0.05, 0.05, 0.1)]
        lo, hi = min(ys), max(ys)
        y0, y1 = w.config.shelf.y_range
        room = min(lo - (y0 + 0.03), (y1 - 0.03) - hi)
        f = w.object_pose(w.fruit).position
        if f[2] > w.config.shelf.middle_z - 0.05:
            r_f = footprint(w, w.fruit)
            room = min(room, max(lo - (f[1] + r_f), (f[1] - r_f) - hi))
        return float(room)

    def _container_move(self, style: ExpertStyle, target: NDArray | None, into_shelf: bool,
                        out_of_shelf: bool) -> list[Keyframe]:
        w = self.world
        c = w.object_pose(w.container).position
        lo, hi = RIM_SIDE_OFFSET if into_shelf else RIM_SIDE_OFFSET_SHELF
        side = np.deg2rad(self.rng.uniform(lo, hi))
        grasp, q = self._rim_grasp(style, c, side)
        if out_of_shelf:
            # turn the pinch toward the facing wall until the hand passes the posts and fruit
            while side > 0.0 and self._shelf_hand_room(grasp - c, q, c) < 0.02:
                side -= np.deg2rad(5.0)
                grasp, q = self._rim_grasp(style, c, side)
        if target is None:
            # a shelf spot where the pinching hand passes the posts and fruit (else the roomiest)
            best: tuple[float, NDArray] | None = None
            for _ in range(40):
                spot = self._free_spot("shelf", w.container)
                room = self._shelf_hand_room(grasp - c, q, spot)
                if best is None or room > best[0]:
                    best = (room, spot)
                if room >= 0.02:
                    break
            assert best is not None
            target = best[1]
        a = approach_axis(q)
        pre = grasp - a * style.approach
        rel = grasp - c
        place_tcp = target + rel + np.array([0, 0, 0.006])
        board = w.config.shelf.middle_z
        obj = w.config.objects[w.container]
        # in front of the shelf, far enough that the held container clears the posts
        stage_x = w.config.shelf.front_x - 2 * obj.radius - 0.05
        shelf_z = board + rel[2] + 0.04 + style.carry_lift * 0.3
        table_z = 0.22 + style.carry_lift
        lift = grasp + np.array([0, 0, 0.03])
        if out_of_shelf:
            # under the top board: come in level, above the rim, then slide down the wall
            pre = grasp - a * 0.035 + np.array([0, 0, 0.012])
            keys = [Keyframe(np.r_[stage_x, pre[1], pre[2]] + self._noise(style), q, OPEN)]
        else:
            keys = [Keyframe(pre + np.array([0, 0, 0.05]) + self._noise(style), q, OPEN)]
        keys += [
            Keyframe(pre, q, OPEN),
            Keyframe(grasp, q, OPEN),
            Keyframe(grasp, q, CLOSED, hold=0.5),
            Keyframe(lift, q, CLOSED),
        ]
        if out_of_shelf:
            keys.append(Keyframe(np.r_[stage_x, lift[1], lift[2]], q, CLOSED))
        if into_shelf:
            keys += [
                Keyframe(np.r_[stage_x, place_tcp[1], shelf_z] + self._noise(style), q, CLOSED),
                Keyframe(np.r_[place_tcp[:2], shelf_z], q, CLOSED),
            ]
        else:
            keys.append(
                Keyframe(np.r_[place_tcp[:2], table_z] + self._noise(style), q, CLOSED)
            )
        keys += [
            Keyframe(place_tcp, q, CLOSED),
            Keyframe(place_tcp, q, OPEN, hold=0.4),
            Keyframe(place_tcp - a * (style.approach + 0.02), q, OPEN),
        ]
        if into_shelf:
            keys.append(Keyframe(np.r_[stage_x, keys[-1].pos[1], keys[-1].pos[2]], q, OPEN))
        else:
            keys.append(Keyframe(keys[-1].pos + np.array([0, 0, 0.08]), q, OPEN))
        return keys

    def _container_table_shelf(self, style: ExpertStyle) -> list[Keyframe]:
        return self._container_move(style, None, into_shelf=True, out_of_shelf=False)

    def _container_shelf_table(self, style: ExpertStyle) -> list[Keyframe]:
        # the carried container's far rim must come down clear of the shelf's front edge
        w = self.world
        x_max = w.config.shelf.front_x - footprint(w, w.container) - 0.025
        target = self._free_spot("table", w.container)
        for _ in range(40):
            if target[0] <= x_max:
                break
            target = self._free_spot("table", w.container)
        return self._container_move(style, target, into_shelf=False, out_of_shelf=True)
