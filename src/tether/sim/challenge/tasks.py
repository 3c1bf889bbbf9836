"""Challenge task predicates (with the reason for every failure) and their scene resets.

Each predicate reads the simulator only. Shared conditions: the object the robot handled is
released and at rest, the heavy fixtures were not shoved (``FIXTURE_TOLERANCE``) and the play
objects left on the shelf stayed put. Wiping counts the marks erased since the scene's reset.
"""

from __future__ import annotations

import numpy as np

from tether.errors import SimError
from tether.rotations import quat_to_matrix, rot_z
from tether.sim.challenge.config import CabinetConfig, PodConfig, TapeConfig, WipeConfig
from tether.sim.challenge.runtime import sample_marks
from tether.sim.challenge.scene import DOOR_BODY, arm_z, compartment_radius, ring_rest_height
from tether.sim.world import ObjectPose, SimWorld

FIXTURE_TOLERANCE = 0.03  # m a fixture may be shoved
CLUTTER_TOLERANCE = 0.05  # m, as the play tasks' DISTURB_TOLERANCE
REST_SPEED = 0.05  # m/s
POD_TILT = 12.0  # deg
SWING_SPEED = 0.15  # m/s: a roll swinging on the hook hangs; one falling off moves faster


def _part(world: SimWorld, task: str):
    rt = world.challenge
    if rt is None or rt.part.task != task:
        have = "the play scene" if rt is None else f"the {rt.part.task} scene"
        raise SimError(f"task {task!r} needs its challenge scene, but this world is {have} "
                       f"(tether.sim.challenge.config.scene_for)")
    return rt.part


def held(world: SimWorld, body: str) -> bool:
    """Both fingers touch the body (or, for the door, its knob)."""
    return world.contacts_between(body, "left_finger") and world.contacts_between(body, "right_finger")


def _moved(world: SimWorld, name: str, start: dict[str, ObjectPose]) -> float:
    return float(np.linalg.norm(world.object_pose(name).position - start[name].position))


def _common(world: SimWorld, start: dict[str, ObjectPose], fixtures: list[str]) -> str | None:
    for name in fixtures:
        if name in start and (d := _moved(world, name, start)) > FIXTURE_TOLERANCE:
            return f"the {name} was shoved ({d:.3f} m)"
    for name in (world.fruit, world.container):
        if name in start and (d := _moved(world, name, start)) > CLUTTER_TOLERANCE:
            return f"{name} was disturbed (moved {d:.3f} m)"
    return None


def _frame(pose: ObjectPose) -> tuple[np.ndarray, np.ndarray]:
    return pose.position, quat_to_matrix(pose.quat)


# --- predicates -----------------------------------------------------------------------------------


def evaluate_cabinet(world: SimWorld, c: CabinetConfig, start: dict[str, ObjectPose]) -> tuple[bool, str]:
    assert world.challenge is not None
    angle = float(np.rad2deg(world.challenge.door_angle()))
    if held(world, DOOR_BODY):
        return False, f"the knob is still held (door at {angle:.0f} deg)"
    if angle < c.open_angle:
        return False, f"door opened {angle:.0f} deg, needs {c.open_angle:.0f}"
    why = _common(world, start, ["cabinet"])
    return (False, why) if why else (True, "ok")


def tape_on_hook(world: SimWorld, c: TapeConfig) -> tuple[bool, str]:
    """Whether the hook's arm passes through the roll's hole with the roll below it."""
    p, _ = _frame(world.object_pose("tape"))
    hp, hR = _frame(world.object_pose("hook"))
    rel = hR.T @ (p - hp)
    along = -float(rel[0])
    z_arm = arm_z(c, along)
    off = float(np.hypot(rel[1], rel[2] - z_arm))
    if not (0.0 < along < c.arm_length + c.tip_radius):
        return False, (f"tape is not on the hook ({along * 100:.1f} cm along a "
                       f"{c.arm_length * 100:.1f} cm arm)")
    if off > c.inner_radius or rel[2] > z_arm:
        return False, f"tape is not on the hook (its centre is {off * 100:.1f} cm from the arm)"
    return True, "ok"


def evaluate_tape(world: SimWorld, c: TapeConfig, start: dict[str, ObjectPose]) -> tuple[bool, str]:
    if held(world, "tape"):
        return False, "tape is still held"
    z = float(world.object_pose("tape").position[2])
    if z < c.outer_radius + 0.02:
        return False, f"tape is down on the table or its holder (centre {z * 100:.1f} cm up)"
    ok, why = tape_on_hook(world, c)
    if not ok:
        return False, why
    if world.object_speed("tape") > SWING_SPEED:
        return False, "tape is still moving"
    why = _common(world, start, ["hook"])
    return (False, why) if why else (True, "ok")


def pod_seat(world: SimWorld, c: PodConfig) -> tuple[float, float, float]:
    """(radial offset from the compartment's axis, base height above its floor, tilt in deg)."""
    p, R = _frame(world.object_pose("pod"))
    mp, mR = _frame(world.object_pose("machine"))
    rel = mR.T @ (p - mp) - np.array([c.compartment_x, 0.0, c.machine_size[2]])
    tilt = float(np.rad2deg(np.arccos(np.clip(R[:, 2] @ mR[:, 2], -1.0, 1.0))))
    return float(np.hypot(rel[0], rel[1])), float(rel[2]), tilt


def evaluate_pod(world: SimWorld, c: PodConfig, start: dict[str, ObjectPose]) -> tuple[bool, str]:
    if held(world, "pod"):
        return False, "pod is still held"
    radial, height, tilt = pod_seat(world, c)
    outer = compartment_radius(c) + c.wall + c.radius
    if radial > outer:
        where = "on the table" if world.object_pose("pod").position[2] < 0.02 else "beside the compartment"
        return False, f"pod missed the compartment ({radial * 100:.1f} cm off its axis, {where})"
    if height > c.seat_tolerance:
        return False, f"pod is not seated (its base is {height * 100:.1f} cm above the compartment floor)"
    if tilt > POD_TILT:
        return False, f"pod is tilted {tilt:.0f} deg in the compartment"
    why = _common(world, start, ["machine"])
    return (False, why) if why else (True, "ok")


def evaluate_wipe(world: SimWorld, c: WipeConfig, start: dict[str, ObjectPose]) -> tuple[bool, str]:
    assert world.challenge is not None
    erased = world.challenge.erased
    frac = float(erased.mean())
    if held(world, "sponge"):
        return False, f"sponge is still held ({erased.sum()}/{erased.size} marks wiped)"
    if frac < c.success_fraction:
        return False, (f"wiped {erased.sum()}/{erased.size} marks ({frac:.0%}, needs "
                       f"{c.success_fraction:.0%}); pressed at most {world.challenge.max_force:.1f} N")
    why = _common(world, start, ["board"])
    return (False, why) if why else (True, "ok")


def evaluate(world: SimWorld, task: str, start: dict[str, ObjectPose]) -> tuple[bool, str]:
    """Success of a challenge task now, relative to the scene ``start`` (fixtures, clutter)."""
    f = _part(world, task).fixtures
    if isinstance(f, CabinetConfig):
        return evaluate_cabinet(world, f, start)
    if isinstance(f, TapeConfig):
        return evaluate_tape(world, f, start)
    if isinstance(f, PodConfig):
        return evaluate_pod(world, f, start)
    assert isinstance(f, WipeConfig)
    return evaluate_wipe(world, f, start)


# --- resets -------------------------------------------------------------------------------------------


def _draw(rng: np.random.Generator, pl) -> tuple[np.ndarray, float]:
    xy = np.array([rng.uniform(*pl.x), rng.uniform(*pl.y)])
    return xy, float(np.deg2rad(rng.uniform(*pl.yaw)))


def layout(world: SimWorld, rng: np.random.Generator, task: str) -> dict[str, tuple[np.ndarray, float]]:
    """Placements of the clutter and the task's bodies (positions of base centres, yaws)."""
    part = _part(world, task)
    shelf_z = world.config.shelf.middle_z
    out: dict[str, tuple[np.ndarray, float]] = {}
    for name, pl in ((world.fruit, part.clutter.fruit), (world.container, part.clutter.container)):
        xy, yaw = _draw(rng, pl)
        out[name] = (np.r_[xy, shelf_z], float(rng.uniform(-np.pi, np.pi)))
    f = part.fixtures
    if isinstance(f, CabinetConfig):
        xy, yaw = _draw(rng, f.placement)
        out["cabinet"] = (np.r_[xy, 0.0], yaw)
    elif isinstance(f, TapeConfig):
        xy, yaw = _draw(rng, f.holder)
        out["tape_holder"] = (np.r_[xy, 0.0], yaw)
        out["tape"] = (np.r_[xy, ring_rest_height(f) + 0.001], yaw)
        hxy, hyaw = _draw(rng, f.hook)
        out["hook"] = (np.r_[hxy, 0.0], hyaw)
    elif isinstance(f, PodConfig):
        xy, yaw = _draw(rng, f.pod_placement)
        out["pod"] = (np.r_[xy, 0.0], yaw)
        mxy, myaw = _draw(rng, f.machine)
        out["machine"] = (np.r_[mxy, 0.0], myaw)
    else:
        assert isinstance(f, WipeConfig)
        xy, yaw = _draw(rng, f.board)
        out["board"] = (np.r_[xy, 0.0], yaw)
        sxy, syaw = _draw(rng, f.sponge_placement)
        out["sponge"] = (np.r_[sxy, 0.0], syaw)
    return out


def reset_scene(world: SimWorld, rng: np.random.Generator, task: str) -> None:
    """A fresh random scene for ``task``: arm at home, bodies placed, marks redrawn, settled."""
    placements = layout(world, rng, task)
    rt = world.challenge
    if rt is not None and rt.wipe is not None:
        rt.set_marks(sample_marks(rng, rt.wipe))
    world.reset(placements)


def world_point(pose: ObjectPose, local) -> np.ndarray:
    """A point given in a body's yaw frame (bodies stand upright) in the world frame."""
    return pose.position + rot_z(pose.yaw) @ np.asarray(local, float)
