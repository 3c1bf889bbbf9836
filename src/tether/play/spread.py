"""Where play sets an object down on the table: spread over the area, not on the demos' spots.

A warped placement on a static surface keeps its demo's drop-off spot, so play with 10 demos puts
the bowl back on about 10 spots, and the scenes that follow repeat them (play's bowl positions had
half the spread of the evaluation's layouts, and the downstream policies paid for it). Where the
object goes on the table is free for these tasks, so play chooses it: a spot in the cell's play
zone for that object (``[[layout.zones]]``, what a person marks when setting the cell up) or,
without one, in the box the demos' own drop-off spots span; within ``max_shift_m`` of the warped
demo's own spot (a demo stretched further reaches where its pose cannot); clear of every other
object that vision sees; and far from the spots play already used (Mitchell's best-candidate
sampling, which fills an area evenly as attempts go on).

Spots are the object's centre, not the gripper's: vision locates the object in each demo's first
views, and its offset from that demo's grasp waypoint (the object rides rigidly in the gripper)
turns the demo's set-down waypoint into the object's drop-off spot and a chosen spot back into a
release point. Needs nothing from the simulator: the demos, the cell's layout, the scene estimate of the
two views and play's own earlier choices.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tether.dropoff import grasp_waypoints, setdown_waypoint
from tether.errors import TetherError
from tether.perception.cell import Zone
from tether.perception.estimator import SceneEstimator
from tether.play.config import SpreadConfig
from tether.play.record import AttemptRecord
from tether.policies.tether import Relocate
from tether.summary import DemoSummary
from tether.tasks import TaskLibrary
from tether.world import Observation

FloatArray = NDArray[np.float64]
# measured on the 10 bowl-shelf-table demos: rim-grasp offsets lie within 2.5 cm of their median,
# but for one demo (the bowl beside a shelf post) vision put the centre 6 cm off
OFFSET_TOLERANCE_M = 0.03


@dataclass(frozen=True)
class DropoffRegion:
    """Where a task may set its object down (a box of object centres), and each demo's grasp →
    object offset (a rim grasp holds the bowl's centre ~8 cm from the gripper, in the direction
    that demo grasped it)."""

    lo: FloatArray  # (x, y) corners of the box
    hi: FloatArray
    offset: FloatArray  # object centre − gripper (x, y), the median over the demos
    offsets: Mapping[int, FloatArray] = field(default_factory=dict)  # per demo episode, where vision saw it

    def offset_of(self, episode: int | None) -> FloatArray:
        """That demo's offset where vision saw its object, else (or with no demo) the median."""
        return self.offset if episode is None else self.offsets.get(episode, self.offset)

    def contains(self, xy: FloatArray) -> bool:
        return bool(np.all(np.asarray(xy) >= self.lo) and np.all(np.asarray(xy) <= self.hi))

    def release_point(self, spot: FloatArray, episode: int | None = None) -> FloatArray:
        """Where the gripper lets go for the object to stand at ``spot`` (with that demo's grasp)."""
        return np.asarray(spot, float) - self.offset_of(episode)

    def spot_of(self, release: FloatArray, episode: int | None = None) -> FloatArray:
        """Where the object stands when the gripper lets go at ``release``."""
        return np.asarray(release, float) + self.offset_of(episode)


def grasp_offset(demo: DemoSummary, estimator: SceneEstimator, role: str
                 ) -> tuple[FloatArray, float] | None:
    """Object centre − grasp waypoint (x, y) in a demo, and the object's radius, from vision on
    the demo's first views (the grasp is the last one before the set-down)."""
    setdown = setdown_waypoint(demo.actions, demo.waypoint_idx)
    grasps = [g for g in grasp_waypoints(demo.actions, demo.waypoint_idx) if setdown is None or g < setdown]
    if not grasps:
        return None
    obj = estimator.estimate_images(demo.images).objects.get(role)
    if obj is None or obj.position is None:
        return None
    offset = np.asarray(obj.position[:2], float) - np.asarray(demo.waypoints, float)[max(grasps), :2]
    return offset, float(obj.radius or 0.0)


def dropoff_region(demos: Sequence[DemoSummary], located: Sequence[tuple[FloatArray, float] | None],
                   zone: Zone | None = None) -> DropoffRegion | None:
    """The zone, or the box of the demos' set-down spots (object centres, each demo's offset). The
    median offset stands in for a demo vision did not locate, or located far from the others. None
    when vision never located the object, or, without a zone, when fewer than two demos set it
    down or their spots span no area."""
    offsets = {d.episode: k[0] for d, k in zip(demos, located, strict=True) if k is not None}
    if not offsets:
        return None
    median = np.median(np.array(list(offsets.values())), axis=0)
    # one demo's view can mislead vision (a post hides part of the bowl): far from the others'
    # offsets, a demo's own is not trusted and the median stands in
    offsets = {e: o for e, o in offsets.items() if np.linalg.norm(o - median) <= OFFSET_TOLERANCE_M}
    if zone is not None:
        return DropoffRegion(np.array([zone.x[0], zone.y[0]]), np.array([zone.x[1], zone.y[1]]), median,
                             offsets)
    spots = []
    for d in demos:
        t = setdown_waypoint(d.actions, d.waypoint_idx)
        if t is not None:
            spots.append(np.asarray(d.waypoints, float)[t, :2] + offsets.get(d.episode, median))
    if len(spots) < 2:
        return None
    xy = np.array(spots)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    if np.any(hi - lo < 1e-3):
        return None
    return DropoffRegion(lo, hi, median, offsets)


def choose_spot(region: DropoffRegion, used: Iterable[Sequence[float]],
                obstacles: Iterable[tuple[Sequence[float], float]], rng: np.random.Generator,
                cfg: SpreadConfig | None = None, near: tuple[FloatArray, float] | None = None
                ) -> FloatArray | None:
    """A free (x, y) in the region: of ``cfg.candidates`` uniform draws that keep each obstacle
    (centre, least distance) clear, the one farthest from every ``used`` spot; None when no draw
    is clear. With ``near`` (centre, radius) the draws keep within the radius of the centre, and
    the centre itself is a candidate too if it lies in the region (a warped demo whose own spot is
    far outside it, e.g. after a bad match of the drop-off keypoint, gets no spot)."""
    cfg = cfg or SpreadConfig()
    if cfg.candidates < 1:
        raise ValueError(f"candidates must be >= 1, got {cfg.candidates}")
    lo, hi = np.asarray(region.lo, float), np.asarray(region.hi, float)
    if near is not None:
        centre, radius = np.asarray(near[0], float), float(near[1])
        lo, hi = np.maximum(lo, centre - radius), np.minimum(hi, centre + radius)
    draws = np.empty((0, 2))
    if np.all(hi > lo):
        draws = rng.uniform(lo, hi, size=(cfg.candidates * 4, 2))  # spares for the obstacles
        if near is not None:
            draws = draws[np.linalg.norm(draws - centre, axis=1) <= radius][: cfg.candidates]
    if near is not None and region.contains(centre):
        draws = np.vstack([draws, centre[None]])
    for c, distance in obstacles:
        draws = draws[np.linalg.norm(draws - np.asarray(c, float)[:2], axis=1) >= distance]
    if near is None:
        draws = draws[: cfg.candidates]
    if not len(draws):
        return None
    past = np.array([np.asarray(u, float)[:2] for u in used]).reshape(-1, 2)
    if not len(past):
        return draws[0]
    gap = np.linalg.norm(draws[:, None] - past[None], axis=2).min(axis=1)
    return draws[int(np.argmax(gap))]


class DropoffSpreader:
    """One world's choice of drop-off spots, from its demos, its cell's zones and its own history."""

    def __init__(self, estimator: SceneEstimator, library: TaskLibrary,
                 summaries: Mapping[str, Sequence[DemoSummary]], seed: int, cfg: SpreadConfig | None = None,
                 log: Callable[[str], None] | None = None) -> None:
        self.estimator = estimator
        self.library = library
        self.summaries = summaries
        self.seed = seed
        self.cfg = cfg or SpreadConfig()
        self.log = log or (lambda _msg: None)
        self._regions: dict[str, DropoffRegion | None] = {}

    def applies(self, task: str) -> bool:
        spec = self.library.get(task)
        return spec.places_on_surface and spec.target in self.cfg.surfaces

    def region(self, task: str) -> DropoffRegion | None:
        """The task's drop-off region (learned once, from vision on its demos' first views)."""
        if task not in self._regions:
            spec = self.library.get(task)
            role = spec.role or ""
            demos = list(self.summaries.get(task, []))
            located = [grasp_offset(d, self.estimator, role) for d in demos]
            zone = self.estimator.setup.layout.zone(spec.target or "", role)
            self._regions[task] = dropoff_region(demos, located, zone)
            if self._regions[task] is None:
                self.log(f"warning: {task}: no drop-off region (no zone, too few demos or the object "
                         "not seen in them); the demos' own spots are used")
        return self._regions[task]

    def relocator(self, index: int, observation: Observation, task: str, recent: Sequence[AttemptRecord]
                  ) -> Relocate | None:
        """For attempt ``index``: the map from a demo and its warped release point to the release
        point to use (a free spot within ``max_shift_m`` of the demo's own, far from the spots used
        before), or None where play keeps the demos' own spots (and their drop-off check)."""
        if not self.applies(task):
            return None
        region = self.region(task)
        if region is None:
            return None
        spec = self.library.get(task)
        same = {t.name for t in self.library.specs.values() if (t.role, t.target) == (spec.role, spec.target)}
        used = [r.act.place_at for r in recent if r.act is not None and r.act.place_at is not None
                and r.act.task in same]
        seen = self.estimator.estimate(observation).objects
        me = seen.get(spec.role or "")
        mine = (me.radius if me is not None and me.radius is not None else 0.0) + self.cfg.margin_m
        others = [(o.position, mine + (o.radius or 0.0)) for role, o in seen.items()
                  if role != spec.role and o.position is not None]
        seed = [self.seed, index, 23]  # its own stream: the rest of the attempt draws as before

        def relocate(episode: int, release: FloatArray) -> FloatArray | None:
            own = region.spot_of(release, episode)
            rng = np.random.default_rng(seed)  # the same draws whichever demo the policy tries
            spot = choose_spot(region, used, others, rng, self.cfg, near=(own, self.cfg.max_shift_m))
            return None if spot is None else region.release_point(spot, episode)

        return relocate

    def spot(self, task: str, episode: int, release_at: Sequence[float]) -> tuple[float, float]:
        """Where the object stands when demo ``episode``'s gripper lets go at ``release_at``."""
        region = self.region(task)
        if region is None:
            raise TetherError(f"{task}: no drop-off region, so no relocated placement to locate")
        xy = region.spot_of(np.asarray(release_at, float), episode)
        return float(xy[0]), float(xy[1])
