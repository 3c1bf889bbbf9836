"""Seeded scene randomisation: where each object starts, given which task is to be attempted."""

from __future__ import annotations

import numpy as np

from tether.errors import SimError
from tether.sim.config import Region
from tether.sim.scene import BOTTOM_THICKNESS
from tether.sim.tasks import get_task
from tether.sim.world import SimWorld

Placements = dict[str, tuple[np.ndarray, float]]


def footprint(world: SimWorld, name: str) -> float:
    return float(world.config.objects[name].radius)


# On the shelf the hand comes in level and is this wide (half, m): objects side by side there
# need this much more room in y than their footprints, or the hand meets the neighbour.
SHELF_HAND_HALF_WIDTH = 0.10
# The expert's level approach to an object on the table points this far (deg) clockwise of the
# object's bearing from the robot base (the Panda's wrist cannot take the straight bearing).
LEVEL_YAW_OFFSET = (25.0, 45.0)


def level_corridor_gap(target: np.ndarray, yaw: float, occupied: list[tuple[np.ndarray, float]],
                       hand_z: float = 0.06, tilt: float = 0.0,
                       heights: list[float] | None = None) -> float:
    """Least gap (m) between a level hand coming to ``target`` along ``yaw`` and the occupants.

    The hand (±0.1 m wide) sweeps the 0.3 m behind the fingertips while it slides in from its
    stand-off, the wrist (±0.05 m) the next 0.12 m. With ``heights`` (occupant tops) parts that a
    downward ``tilt`` lifts 1 cm above an occupant do not count.
    """
    a = np.array([np.cos(yaw), np.sin(yaw)])
    side = np.array([-a[1], a[0]])
    parts = [(d, o, 0.035) for d in np.linspace(0.03, 0.30, 10) for o in (-0.1, -0.05, 0, 0.05, 0.1)]
    parts += [(d, o, 0.05) for d in np.linspace(0.32, 0.42, 4) for o in (-0.05, 0.0, 0.05)]
    tops = heights if heights is not None else [np.inf] * len(occupied)
    gaps = [float(np.linalg.norm(target[:2] - a * d + side * o - c[:2])) - r
            for d, o, half in parts for (c, r), top in zip(occupied, tops, strict=True)
            if hand_z + d * np.sin(tilt) - half < c[2] + top + 0.01]
    return min(gaps, default=1.0)


def level_approach_free(target: np.ndarray, occupied: list[tuple[np.ndarray, float]],
                        gap: float = 0.01) -> bool:
    """Whether some level approach yaw the expert may use reaches ``target`` past the occupants."""
    bearing = float(np.arctan2(target[1], target[0]))
    offs = np.deg2rad(np.arange(LEVEL_YAW_OFFSET[0], LEVEL_YAW_OFFSET[1] + 0.1, 5.0))
    return any(level_corridor_gap(target, bearing - o, occupied) > gap for o in offs)


def sample_free_xy(
    rng: np.random.Generator,
    region: Region,
    radius: float,
    occupied: list[tuple[np.ndarray, float]],
    separation: float,
    tries: int = 400,
    lane: bool = False,
) -> np.ndarray:
    """A uniform point in the region at least ``radius + r + separation`` from every occupant.

    With ``lane`` (shelf placements) neighbours must also be apart in y by the hand's half width
    plus the larger footprint, so a level approach to either object passes the other.
    """
    for _ in range(tries):
        xy = np.array([rng.uniform(*region.x), rng.uniform(*region.y)])
        if all(np.linalg.norm(xy - c[:2]) >= radius + r + separation for c, r in occupied) and (
            not lane
            or all(
                abs(xy[1] - c[1]) >= SHELF_HAND_HALF_WIDTH + max(radius, r) + 0.01
                for c, r in occupied
                if abs(c[2] - 0.0) > 0.05  # only neighbours that are on the shelf too
            )
        ):
            return xy
    raise SimError("could not place an object without overlap; enlarge the placement regions")


def sample_layout(world: SimWorld, rng: np.random.Generator, task: str | None = None) -> Placements:
    """Object placements satisfying ``task``'s precondition (or any valid play state)."""
    cfg = world.config
    fruit, cont = world.fruit, world.container
    if task is None:
        fruit_loc = rng.choice(["table", "shelf", "bowl"])
        cont_loc = "table" if fruit_loc == "bowl" else rng.choice(["table", "shelf"])
    else:
        t = get_task(task)
        if t.role == "fruit":
            fruit_loc = t.source
            cont_loc = "table" if t.source == "bowl" or t.target == "bowl" else rng.choice(
                ["table", "shelf"]
            )
        else:
            cont_loc = t.source
            fruit_loc = rng.choice(["table", "shelf"])
    yaw = lambda: float(np.deg2rad(rng.uniform(*cfg.yaw_range)))  # noqa: E731
    out: Placements = {}
    occupied: list[tuple[np.ndarray, float]] = []
    sep = cfg.min_separation
    surface_z = {"table": 0.0, "shelf": cfg.shelf.middle_z}
    region = cfg.region(cont_loc, "container")
    shelf_target = task is not None and get_task(task).target == "shelf"
    if cont_loc == "shelf" and (fruit_loc == "shelf" or shelf_target):
        # both on the shelf: the container takes one end so the fruit's lane stays free
        lo, hi = region.y
        end = (lo, lo + 0.06) if rng.random() < 0.5 else (hi - 0.06, hi)
        region = Region(x=region.x, y=end)
    xy = sample_free_xy(rng, region, footprint(world, cont), occupied, sep)
    level_pick = shelf_target and task is not None and get_task(task).role == "fruit"
    if level_pick and cont_loc == "table" and fruit_loc == "table":
        # the fruit will be picked level: the container must leave the hand a way in
        fr = cfg.region("table", "fruit")
        for _ in range(200):
            fxy = sample_free_xy(rng, fr, footprint(world, fruit), [(np.r_[xy, 0.0],
                                 footprint(world, cont))], sep)
            if level_approach_free(fxy, [(np.r_[xy, 0.0], footprint(world, cont))]):
                break
            xy = sample_free_xy(rng, region, footprint(world, cont), occupied, sep)
    out[cont] = (np.r_[xy, surface_z[cont_loc]], yaw())
    occupied.append((out[cont][0], footprint(world, cont)))
    if fruit_loc == "bowl":
        off = rng.uniform(-0.008, 0.008, 2)
        out[fruit] = (np.r_[xy + off, BOTTOM_THICKNESS], yaw())
    else:
        region = cfg.region(fruit_loc, "fruit")
        if fruit_loc == "shelf" and shelf_target:
            lo, hi = region.y  # the container is coming: keep to one end
            region = Region(x=region.x, y=(lo, lo + 0.05) if rng.random() < 0.5 else (hi - 0.05, hi))
        fxy = sample_free_xy(rng, region, footprint(world, fruit), occupied, sep,
                             lane=fruit_loc == "shelf")
        if fruit_loc == "table" and shelf_target:
            for _ in range(200):  # a fruit spot the level hand can reach past the container
                if level_approach_free(fxy, occupied):
                    break
                fxy = sample_free_xy(rng, region, footprint(world, fruit), occupied, sep)
        out[fruit] = (np.r_[fxy, surface_z[fruit_loc]], yaw())
        occupied.append((out[fruit][0], footprint(world, fruit)))
    for name in world.distractor_names:
        dxy = sample_free_xy(rng, cfg.regions["table"], footprint(world, name), occupied, sep)
        out[name] = (np.r_[dxy, 0.0], yaw())
        occupied.append((out[name][0], footprint(world, name)))
    return out
