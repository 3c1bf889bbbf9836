"""Scenes no task can go on from, made by hand: what a knocked-over or lost object looks like.

For scoring what sees them (the vision intervention detector, the scene estimator) on states
that play reaches only rarely. Privileged: it moves objects, as only a simulator (or a person) can.
"""

from __future__ import annotations

import numpy as np

from tether.rotations import axis_angle_quat, quat_multiply, yaw_quat
from tether.sim.world import SimWorld

STUCK = ("fruit-lying-table", "fruit-lying-shelf", "fruit-lying-bowl", "container-upside-down",
         "fruit-off-table", "container-off-table", "fruit-out-of-reach", "container-out-of-reach")


def _lying_quat(rng: np.random.Generator) -> np.ndarray:
    axis = np.r_[rng.normal(size=2), 0.0]
    return quat_multiply(axis_angle_quat(axis, np.pi / 2), yaw_quat(rng.uniform(-np.pi, np.pi)))


def stuck_scene(world: SimWorld, rng: np.random.Generator, kind: str) -> None:
    """A scene no task can go on from, made by hand (what a knocked-over object looks like)."""
    cfg, f, c = world.config, world.fruit, world.container
    if kind == "fruit-lying-shelf":
        world.truth.reset_scene(rng, "pineapple-shelf-table")
    elif kind == "fruit-lying-bowl":
        world.truth.reset_scene(rng, "pineapple-bowl-table")
    else:
        world.truth.reset_scene(rng, "pineapple-table-bowl")
    fp, cp = world.object_pose(f).position, world.object_pose(c).position
    fr = cfg.objects[f].radius
    if kind.startswith("fruit-lying"):
        base = fp.copy()
        if kind == "fruit-lying-bowl":
            base = cp + np.r_[rng.uniform(-0.02, 0.02, 2), 0.02]
        world.set_object_pose(f, base + [0, 0, fr + 0.005], quat=_lying_quat(rng))
    elif kind == "container-upside-down":  # a container on its side rolls back: turned over, it stays
        flip = quat_multiply(axis_angle_quat([1, 0, 0], np.pi), yaw_quat(rng.uniform(-np.pi, np.pi)))
        world.set_object_pose(c, cp + [0, 0, cfg.objects[c].height + 0.01], quat=flip)
    elif kind.endswith("off-table"):
        name = f if kind.startswith("fruit") else c
        world.set_object_pose(name, np.array([rng.uniform(0.3, 0.7), rng.choice([-1, 1]) * 0.95, -0.6]))
    elif kind.endswith("out-of-reach"):
        name = f if kind.startswith("fruit") else c
        world.set_object_pose(name, np.array([rng.uniform(0.05, 0.15), -0.5, 0.0]), yaw=rng.uniform(-3, 3))
    world.settle()
