"""The six play tasks, their instructions, and predicates computed from simulator state.

A task ``OBJ-FROM-TO`` moves the fruit or the container between table, shelf and bowl. Success
means the object ended where it should, is released and at rest, and every other object kept
its place (same location class, moved less than ``DISTURB_TOLERANCE``). The queries here read the
simulator only; they are the ground truth that evaluators are scored against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tether.errors import SimError
from tether.sim.scene import BOTTOM_THICKNESS
from tether.sim.world import ObjectPose, SimWorld
from tether.tasks import PLAY_TASKS

DISTURB_TOLERANCE = 0.05  # m an uninvolved object may be nudged
UPRIGHT_COS = np.cos(np.deg2rad(25.0))
FELL_Z = -0.05
LYING_COS = np.cos(np.deg2rad(50.0))  # a tall fruit tilted further than this lies on its side
REACH_MARGIN = 0.10  # m beyond the table placement region that tasks still reach


@dataclass(frozen=True)
class Task:
    name: str
    role: str  # "fruit" or "container": which scene object the task moves
    source: str  # table | shelf | bowl
    target: str
    instruction: str


# The method's play tasks (tether.tasks) with what the predicates need spelled out.
TASKS: dict[str, Task] = {
    t.name: Task(t.name, str(t.role), str(t.source), str(t.target), t.instruction) for t in PLAY_TASKS
}
TASK_NAMES = tuple(TASKS)


def get_task(name: str) -> Task:
    if name not in TASKS:
        raise SimError(f"unknown task {name!r}; known tasks: {', '.join(TASK_NAMES)}")
    return TASKS[name]


def instruction(task: str, world: SimWorld | None = None) -> str:
    """The instruction, with the variant's object names when a variant swapped them."""
    text = get_task(task).instruction
    if world is not None:
        text = text.replace("pineapple", world.fruit).replace("bowl", world.container)
    return text


# --- scene-state queries ----------------------------------------------------------------------


def is_upright(pose: ObjectPose) -> bool:
    return bool(pose.up[2] > UPRIGHT_COS)


def in_container(world: SimWorld, fruit_pose: ObjectPose | None = None) -> bool:
    """The fruit's centre lies inside the container's cavity (a cone from floor to rim).

    The centre, not the base, decides: a fruit lying on its side against the outside of the
    wall has its base near the container's axis but its centre outside the cavity.
    """
    f = fruit_pose or world.object_pose(world.fruit)
    c = world.object_pose(world.container)
    cfg = world.config.objects[world.container]
    fcfg = world.config.objects[world.fruit]
    half = 0.5 * fcfg.height * (0.78 if fcfg.kind == "pineapple" else 1.0)
    centre = f.position + half * f.up
    rel = centre - c.position
    # container frame: height along its own axis, distance from that axis
    along = float(rel @ c.up)
    radial = float(np.linalg.norm(rel - along * c.up))
    if not (BOTTOM_THICKNESS - 0.005 < along < cfg.height + 0.03):
        return False
    s = np.clip(along / cfg.height, 0.0, 1.0)
    wall = cfg.bottom_radius + (cfg.radius - cfg.bottom_radius) * s
    return bool(radial < wall)


def on_shelf(world: SimWorld, pose: ObjectPose) -> bool:
    s = world.config.shelf
    x, y, z = pose.position
    inside = s.front_x < x < s.front_x + s.depth and s.y_range[0] < y < s.y_range[1]
    return bool(inside and abs(z - s.middle_z) < 0.03)


def on_table(world: SimWorld, pose: ObjectPose) -> bool:
    t = world.config.table
    x, y, z = pose.position
    inside = abs(x - t.center[0]) < t.size[0] / 2 and abs(y - t.center[1]) < t.size[1] / 2
    return bool(inside and abs(z) < 0.03)


def fell_off(world: SimWorld, name: str) -> bool:
    """True when the object is below the table top or outside its footprint."""
    pose = world.object_pose(name)
    t = world.config.table
    x, y, z = pose.position
    outside = abs(x - t.center[0]) > t.size[0] / 2 or abs(y - t.center[1]) > t.size[1] / 2
    return bool(z < FELL_Z or outside)


def is_tall(world: SimWorld, name: str) -> bool:
    """Objects taller than wide have a side to lie on (the pineapple); round fruit do not."""
    cfg = world.config.objects[name]
    return cfg.kind != "round_fruit" and cfg.height > 2.0 * cfg.radius


def lying(world: SimWorld, name: str) -> bool:
    """A tall object on its side: every demo grasps it standing, so no task picks it up."""
    pose = world.object_pose(name)
    return is_tall(world, name) and not world.is_grasped(name) and bool(pose.up[2] < LYING_COS)


def out_of_reach(world: SimWorld, name: str) -> bool:
    """On the table but well outside where tasks put things (behind the shelf, at the base)."""
    pose = world.object_pose(name)
    if not on_table(world, pose):
        return False
    r = world.config.regions["table"]
    x, y = pose.position[:2]
    return not (r.x[0] - REACH_MARGIN < x < r.x[1] + REACH_MARGIN
                and r.y[0] - REACH_MARGIN < y < r.y[1] + REACH_MARGIN)


def location(world: SimWorld, name: str) -> str:
    """``table``, ``shelf``, ``bowl`` (fruit in the container), ``gripper``, ``fallen`` or ``other``."""
    pose = world.object_pose(name)
    if fell_off(world, name):
        return "fallen"
    if name == world.fruit and in_container(world, pose):
        return "bowl"
    if world.is_grasped(name) and pose.position[2] > 0.02:
        return "gripper"
    if on_shelf(world, pose):
        return "shelf"
    if on_table(world, pose):
        return "table"
    return "other"


def needs_intervention(world: SimWorld) -> str | None:
    """A cause when no task can fix the scene, else None.

    Fallen objects, a container that is not upright, a fruit stuck between locations or lying on
    its side, an object pushed out of reach: the demos cover none of these, so play would only
    push things further; in sim a reset stands in for the person who would step in.
    """
    for n in world.object_names:
        if fell_off(world, n):
            return f"{n} fell off the table"
    if not is_upright(world.object_pose(world.container)):
        return f"{world.container} is not upright"
    if location(world, world.fruit) == "other" and not world.is_grasped(world.fruit):
        return f"{world.fruit} is stuck outside every task location"
    if lying(world, world.fruit) and location(world, world.fruit) in ("table", "shelf", "bowl"):
        return f"{world.fruit} is lying on its side"
    for n in (world.fruit, world.container):
        if out_of_reach(world, n):
            return f"{n} is out of reach"
    return None


# --- predicates -------------------------------------------------------------------------------


def _mover(world: SimWorld, task: Task) -> str:
    return world.fruit if task.role == "fruit" else world.container


def evaluate(world: SimWorld, task_name: str, start: dict[str, ObjectPose]) -> tuple[bool, str]:
    """Task success from the simulator, with the reason when it failed.

    Success: the moved object is at the target, released and at rest (a container also upright),
    and every other object stayed within ``DISTURB_TOLERANCE`` of where it started.
    """
    task = get_task(task_name)
    mover = _mover(world, task)
    where = location(world, mover)
    if where != task.target:
        return False, f"{mover} ended at {where}, not {task.target}"
    if world.is_grasped(mover):
        return False, f"{mover} is still held"
    if world.object_speed(mover) > 0.05:
        return False, f"{mover} is still moving"
    if task.role == "container" and not is_upright(world.object_pose(mover)):
        return False, f"{mover} is not upright"
    for name, before in start.items():
        if name == mover:
            continue
        now = world.object_pose(name)
        moved = float(np.linalg.norm(now.position - before.position))
        if moved > DISTURB_TOLERANCE:
            return False, f"{name} was disturbed (moved {moved:.3f} m)"
        if name == world.container and is_upright(now) != is_upright(before):
            return False, f"{name} was tipped over"
    return True, "ok"
