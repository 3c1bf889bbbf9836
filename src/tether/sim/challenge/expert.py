"""Scripted experts for the challenge tasks, with a per-demo style as the play expert has.

Like :class:`tether.sim.expert.ScriptedExpert` (which dispatches here, and checks every plan
against the world's IK), each demo draws its speed, stand-offs, grasp depth, small waypoint
noise and the task's own choices: how far the door is opened and how fast, the wiping pattern
and pressure, where on the arm the roll is hung, how low the pod is let go. Grasps are top-down;
the knob, roll and sponge are pinched across their thin side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tether import rotations
from tether.sim.challenge.config import CabinetConfig, PodConfig, TapeConfig, WipeConfig
from tether.sim.challenge.scene import arm_z, hinge_offset, knob_offset
from tether.sim.challenge.tasks import world_point
from tether.sim.expert import CLOSED, OPEN, Keyframe, top_down
from tether.sim.world import SimWorld

Rows = list[NDArray[np.float64]]


@dataclass
class ChallengeStyle:
    speed: float  # m/s of free moves
    approach: float  # m of vertical stand-off above a grasp
    noise: float  # m of waypoint noise on free moves

    @classmethod
    def sample(cls, rng: np.random.Generator) -> ChallengeStyle:
        return cls(rng.uniform(0.18, 0.28), rng.uniform(0.05, 0.09), 0.002)


def _min_jerk(s: NDArray[np.float64]) -> NDArray[np.float64]:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


class _Plan:
    """Rows of (xyz, wxyz, gripper) built move by move; the gripper toggles on arrival."""

    def __init__(self, world: SimWorld) -> None:
        self.hz = world.config.control_hz
        p, q = world.tcp_pose()
        self.pos, self.quat, self.grip = p, q, OPEN
        self.rows: Rows = []

    def move(self, keys: list[Keyframe], speed: float) -> None:
        for k in keys:
            dist = float(np.linalg.norm(k.pos - self.pos))
            ang = rotations.angle_between(self.quat, k.quat)
            n = max(int(np.ceil(max(dist / speed, ang / 1.2, 0.25) * self.hz)), 1)
            s = _min_jerk(np.arange(1, n + 1) / n)
            quats = np.atleast_2d(rotations.slerp(self.quat, k.quat, s))
            for si, q in zip(s, quats, strict=True):
                self.rows.append(np.r_[self.pos + si * (k.pos - self.pos), q, self.grip])
            self.pos, self.quat, self.grip = k.pos.copy(), quats[-1].copy(), k.gripper
            self.rows += [np.r_[self.pos, self.quat, self.grip]] * int(round(k.hold * self.hz))

    def path(self, positions: NDArray[np.float64], quats: NDArray[np.float64]) -> None:
        """Follow given per-step poses (already timed) with the gripper as it is."""
        for p, q in zip(positions, quats, strict=True):
            self.rows.append(np.r_[p, q, self.grip])
        self.pos, self.quat = positions[-1].copy(), quats[-1].copy()

    def done(self) -> NDArray[np.float64]:
        out = np.array(self.rows + [np.r_[self.pos, self.quat, self.grip]] * int(0.4 * self.hz))
        out[:, 3:7] = rotations.continuous_signs(out[:, 3:7])
        return out


def _yaw_near(yaw: float, ref: float = 0.0) -> float:
    """A top-down hand is symmetric under a half turn: the equivalent yaw nearest ``ref``."""
    return float(ref + (yaw - ref + np.pi / 2) % np.pi - np.pi / 2)


def _noise(rng: np.random.Generator, s: ChallengeStyle) -> NDArray[np.float64]:
    return rng.normal(0, s.noise, 3)


# --- the four tasks ---------------------------------------------------------------------------


def plan_cabinet(world: SimWorld, c: CabinetConfig, rng: np.random.Generator) -> NDArray[np.float64]:
    """Pinch the knob's stem, pull it round the hinge (hand turning with the door), let go, lift."""
    s = ChallengeStyle.sample(rng)
    cab = world.object_pose("cabinet")
    psi = cab.yaw
    hinge = world_point(cab, hinge_offset(c))
    k = knob_offset(c) + np.array([0.0, rng.uniform(-0.002, 0.002), rng.uniform(-0.003, 0.002)])
    open_to = np.deg2rad(rng.uniform(max(c.open_angle + 15.0, 75.0), min(c.max_angle - 12.0, 92.0)))
    rate = np.deg2rad(rng.uniform(30.0, 50.0))  # deg/s of the pull

    def knob(theta: float) -> NDArray[np.float64]:
        return hinge + rotations.rot_z(psi + theta) @ k

    yaw0 = _yaw_near(psi)
    q0 = top_down(yaw0)
    g = knob(0.0)
    p = _Plan(world)
    p.move([Keyframe(g + np.array([0, 0, s.approach + 0.04]) + _noise(rng, s), q0, OPEN),
            Keyframe(g + np.array([0, 0, 0.012]), q0, OPEN),
            Keyframe(g, q0, OPEN),
            Keyframe(g, q0, CLOSED, hold=0.4)], s.speed)
    n = max(int(np.ceil(open_to / rate * p.hz)), 2)
    th = open_to * _min_jerk(np.arange(1, n + 1) / n)
    p.path(np.array([knob(t) for t in th]), np.array([top_down(yaw0 + t) for t in th]))
    end, q_end = p.pos.copy(), p.quat.copy()
    p.move([Keyframe(end, q_end, OPEN, hold=0.3),
            Keyframe(end + np.array([0, 0, 0.08]), q_end, OPEN)], s.speed)
    return p.done()


def plan_tape(world: SimWorld, c: TapeConfig, rng: np.random.Generator) -> NDArray[np.float64]:
    """Pinch the roll's top across its width, carry it to the hook, slide it onto the arm, let go."""
    s = ChallengeStyle.sample(rng)
    tape, hook = world.object_pose("tape"), world.object_pose("hook")
    # TCP below the roll's top: a pinch only 2-4 mm deep let the roll slip out of the pads while
    # carried in 8 of 120 held-out scenes; 6-9 mm keeps the pads' bottoms above the arm at release
    depth = rng.uniform(0.006, 0.009)
    top = tape.position + np.array([0, 0, c.outer_radius - depth])
    q_pick = top_down(_yaw_near(tape.yaw - np.pi / 2, -np.pi / 2))
    q_hang = top_down(_yaw_near(hook.yaw - np.pi / 2, -np.pi / 2))
    # slide in with the hole's top well above the arm's root and tip (a pinched roll creeps a few
    # mm down the fingers while carried), a little past half-way along the arm, then lower the roll
    # nearly onto the arm before letting go (a falling roll can be dragged off by a finger)
    clear = rng.uniform(0.009, 0.011)
    highest = max(c.arm_height + c.post_lip, arm_z(c, c.arm_length) + c.tip_rise) + c.arm_radius
    centre_z = highest + clear - c.inner_radius
    span = c.arm_length - c.tip_radius - c.post_radius
    mid = c.post_radius + span * rng.uniform(0.5, 0.6)
    tcp_z = centre_z + c.outer_radius - depth
    hang = world_point(hook, [-mid, 0.0, tcp_z])
    rest_drop = centre_z - (arm_z(c, mid) + c.arm_radius - c.inner_radius)
    rest = hang - np.array([0, 0, max(rest_drop - 0.007, 0.0)])
    front = world_point(hook, [-c.arm_length - c.outer_radius - rng.uniform(0.0, 0.02), 0.0, tcp_z])
    carry = max(tcp_z, top[2]) + 0.10 + rng.uniform(0.0, 0.03)
    p = _Plan(world)
    p.move([Keyframe(top + np.array([0, 0, s.approach]) + _noise(rng, s), q_pick, OPEN),
            Keyframe(top, q_pick, OPEN),
            Keyframe(top, q_pick, CLOSED, hold=0.4),
            Keyframe(np.r_[top[:2], carry], q_pick, CLOSED),
            Keyframe(np.r_[front[:2], carry] + _noise(rng, s), q_hang, CLOSED),
            Keyframe(front, q_hang, CLOSED, hold=0.2)], s.speed)
    p.move([Keyframe(hang, q_hang, CLOSED, hold=0.2),
            Keyframe(rest, q_hang, CLOSED, hold=0.2),
            Keyframe(rest, q_hang, OPEN, hold=0.4)], s.speed * 0.4)
    p.move([Keyframe(rest + np.array([0, 0, 0.07]), q_hang, OPEN, hold=rng.uniform(0.8, 1.2))], s.speed)
    return p.done()  # (watching the roll stop swinging)


def plan_pod(world: SimWorld, c: PodConfig, rng: np.random.Generator) -> NDArray[np.float64]:
    """Pick the pod from above, carry it over the compartment, lower it in, let go just above the seat."""
    s = ChallengeStyle.sample(rng)
    pod, machine = world.object_pose("pod"), world.object_pose("machine")
    depth = rng.uniform(0.005, 0.008)
    grasp = pod.position + np.array([0, 0, c.height - depth])
    yaw = _yaw_near(machine.yaw + np.deg2rad(rng.uniform(-15, 15)))
    q = top_down(yaw)
    floor = machine.position[2] + c.machine_size[2]
    axis = world_point(machine, [c.compartment_x, 0.0, 0.0])
    release = np.r_[axis[:2], floor + rng.uniform(0.002, 0.004) + c.height - depth]
    carry = floor + c.depth + c.height + rng.uniform(0.04, 0.07)
    p = _Plan(world)
    p.move([Keyframe(grasp + np.array([0, 0, s.approach]) + _noise(rng, s), q, OPEN),
            Keyframe(grasp, q, OPEN),
            Keyframe(grasp, q, CLOSED, hold=0.5),
            Keyframe(np.r_[grasp[:2], carry], q, CLOSED),
            Keyframe(np.r_[release[:2], carry] + _noise(rng, s) * 0.5, q, CLOSED),
            Keyframe(release + np.array([0, 0, c.depth * 0.6]), q, CLOSED, hold=0.2)], s.speed)
    p.move([Keyframe(release, q, CLOSED, hold=0.2),
            Keyframe(release, q, OPEN, hold=0.4)], s.speed * 0.35)
    p.move([Keyframe(release + np.array([0, 0, 0.08]), q, OPEN)], s.speed)
    return p.done()


def plan_wipe(world: SimWorld, c: WipeConfig, rng: np.random.Generator) -> NDArray[np.float64]:
    """Pick the sponge, press it on the board and wipe the marked area in rows, let go on the board."""
    s = ChallengeStyle.sample(rng)
    sponge, board = world.object_pose("sponge"), world.object_pose("board")
    sx, _, sz = c.sponge_size
    depth = rng.uniform(0.010, 0.014)
    grasp = sponge.position + np.array([0, 0, sz - depth])
    q = top_down(_yaw_near(sponge.yaw))
    press = rng.uniform(0.003, 0.006)
    z = board.position[2] + c.board_size[2] + sz - depth - press
    ax, ay = np.array(c.mark_area) / 2
    rows = int(rng.integers(2, 4))
    # rows of strokes along the board's y, spread over its x so the sponge covers the marked area
    reach = max(ax - sx / 2 + 0.012, 0.0)
    xs = np.linspace(-reach, reach, rows) + rng.normal(0, 0.003, rows)
    if rng.random() < 0.5:
        xs = xs[::-1]
    y_end = ay + rng.uniform(0.0, 0.015)
    sign = 1.0 if rng.random() < 0.5 else -1.0
    strokes = []
    for i, x in enumerate(xs):
        a, b = -sign * y_end, sign * y_end
        if i % 2:
            a, b = b, a
        strokes += [world_point(board, [x, a, 0.0]), world_point(board, [x, b, 0.0])]
    pts = [np.r_[pt[:2], z] for pt in strokes]
    wipe_speed = rng.uniform(0.10, 0.16)
    p = _Plan(world)
    p.move([Keyframe(grasp + np.array([0, 0, s.approach]) + _noise(rng, s), q, OPEN),
            Keyframe(grasp, q, OPEN),
            Keyframe(grasp, q, CLOSED, hold=0.4),
            Keyframe(grasp + np.array([0, 0, 0.08]), q, CLOSED),
            Keyframe(pts[0] + np.array([0, 0, 0.05]) + _noise(rng, s), q, CLOSED)], s.speed)
    p.move([Keyframe(pts[0], q, CLOSED, hold=0.2)], s.speed * 0.4)
    p.move([Keyframe(pt, q, CLOSED) for pt in pts[1:]], wipe_speed)
    p.move([Keyframe(pts[-1], q, OPEN, hold=0.4),
            Keyframe(pts[-1] + np.array([0, 0, 0.08]), q, OPEN)], s.speed)
    return p.done()


def plan_challenge(world: SimWorld, task: str, rng: np.random.Generator) -> NDArray[np.float64]:
    """A demo of challenge ``task`` from the current scene (the world must be that task's scene)."""
    from tether.sim.challenge.tasks import _part

    f = _part(world, task).fixtures
    if isinstance(f, CabinetConfig):
        return plan_cabinet(world, f, rng)
    if isinstance(f, TapeConfig):
        return plan_tape(world, f, rng)
    if isinstance(f, PodConfig):
        return plan_pod(world, f, rng)
    assert isinstance(f, WipeConfig)
    return plan_wipe(world, f, rng)
