"""The Tether policy: match, triangulate, check, select, warp.

For each candidate demo the keypoints of its initial left/right images are matched into the
current left/right images, triangulated into target waypoints W̃, and checked (ray gap, workspace,
optional cross-view consistency). Among the feasible demos the one whose waypoints moved least,
score = Σ‖W − W̃‖, is warped onto W̃ and re-timed. The plan comes with diagnostics for every demo.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tether.correspondence.base import Matcher, MatchResult, View
from tether.correspondence.feature_cache import FeatureCache
from tether.dropoff import DropoffConfig, check_dropoffs, release_waypoints
from tether.errors import TetherError
from tether.geometry import triangulate_midpoint
from tether.safety import (
    SafetyLimits,
    check_cross_view,
    check_ray_gaps,
    check_speed,
    check_workspace,
    cross_view_distance,
)
from tether.sim.config import SceneConfig
from tether.summary import DemoSummary
from tether.warping import warp_trajectory


class NoFeasibleDemoError(TetherError):
    """No candidate demo passed the checks; ``diagnostics`` says why for each."""

    def __init__(self, message: str, diagnostics: list[DemoDiagnostics]) -> None:
        super().__init__(message)
        self.diagnostics = diagnostics


@dataclass
class DemoDiagnostics:
    episode: int
    matches: dict[str, MatchResult]
    targets: NDArray[np.float64]  # (T, 3) triangulated waypoints W̃
    gaps: NDArray[np.float64]  # (T,) ray gaps
    feasible: bool
    reason: str | None
    score: float  # Σ‖W − W̃‖ (inf when infeasible)


@dataclass
class Plan:
    actions: NDArray[np.float64]  # (M, 8) at the control rate
    source: int  # episode index of the warped demo
    waypoint_idx: NDArray[np.int64]
    targets: NDArray[np.float64]
    diagnostics: list[DemoDiagnostics]
    timings: dict[str, float] = field(default_factory=dict)  # seconds: matching, triangulation, warping

    @property
    def decision_seconds(self) -> float:
        return float(sum(self.timings.values()))


@dataclass(frozen=True)
class PolicyConfig:
    cameras: tuple[str, str] = ("left", "right")
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    min_confidence: float = 0.0  # matches below this make the demo infeasible
    retime: bool = True
    control_hz: float = 15.0
    dropoff: DropoffConfig = field(default_factory=DropoffConfig)

    @classmethod
    def for_scene(cls, scene: SceneConfig, task: str | None = None) -> PolicyConfig:
        """Workspace bounds and control rate taken from a scene config; with ``task``, the
        drop-off check is on when the task puts its object on a fixed surface (table, shelf)."""
        limits = SafetyLimits(workspace_min=scene.workspace_min, workspace_max=scene.workspace_max)
        dropoff = DropoffConfig(enabled=task is not None and task_places_on_surface(task))
        return cls(limits=limits, control_hz=scene.control_hz, dropoff=dropoff)


class TetherPolicy:
    """Few-demo policy by correspondence-driven trajectory warping."""

    def __init__(
        self,
        demos: Sequence[DemoSummary],
        matcher: Matcher,
        config: PolicyConfig | None = None,
        cross_view_matcher: Matcher | None = None,
        *,
        feature_cache: FeatureCache | None = None,
    ) -> None:
        """``feature_cache`` (e.g. the dataset's :func:`~tether.summary.feature_cache_dir`) is
        attached to the matchers that support one, so demo features survive across runs."""
        if not demos:
            raise TetherError("the policy needs at least one demo summary")
        self.demos = list(demos)
        self.matcher = matcher
        self.cross_view_matcher = cross_view_matcher
        self.config = config or PolicyConfig()
        self._demo_cross: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        if feature_cache is not None:
            for m in (matcher, cross_view_matcher):
                attach = getattr(m, "attach_cache", None)  # the oracle has no features to keep
                if attach is not None:
                    attach(feature_cache)

    def _demo_view(self, d: DemoSummary, cam: str) -> View:
        # demo images recur at every decision: worth keeping their features on disk
        return View(d.images[cam], cam, d.calibration[cam], d.sim_state, persistent=True)

    def _match_all(self, pool: list[DemoSummary], obs: dict[str, View]) -> list[dict[str, MatchResult]]:
        """Every demo's keypoints matched into both views.

        A matcher that declares ``parallel_views`` (its state is per image) runs one thread per
        camera: OpenCV and torch release the GIL, so the two views use both cores.
        """
        cams = self.config.cameras

        def view(c: str) -> list[MatchResult]:
            return [self.matcher.match(self._demo_view(d, c), d.keypoints[c], obs[c]) for d in pool]

        if getattr(self.matcher, "parallel_views", False):
            with ThreadPoolExecutor(max_workers=len(cams)) as ex:
                per_cam = dict(zip(cams, ex.map(view, cams), strict=True))
        else:
            per_cam = {c: view(c) for c in cams}
        return [{c: per_cam[c][i] for c in cams} for i in range(len(pool))]

    def _assess(self, d: DemoSummary, obs: dict[str, View], clock: dict[str, float],
                matches: dict[str, MatchResult]) -> DemoDiagnostics:
        cfg = self.config
        a, b = cfg.cameras
        t1 = time.perf_counter()
        targets, gaps = triangulate_midpoint(
            obs[a].calibration, matches[a].pixels, obs[b].calibration, matches[b].pixels
        )
        targets = np.atleast_2d(targets)
        t2 = time.perf_counter()
        clock["triangulation"] += t2 - t1
        reason = check_ray_gaps(gaps, cfg.limits)
        if reason is None:
            low = [c for c in (a, b) if np.any(matches[c].confidence < cfg.min_confidence)]
            if low:
                reason = f"low-confidence match in the {low[0]} view"
        if reason is None:
            reason = check_workspace(targets, cfg.limits, "target waypoint")
        if reason is None and cfg.dropoff.enabled and d.final_images is not None:
            reason = check_dropoffs(
                d.waypoints, release_waypoints(d.actions, d.waypoint_idx),
                d.images, d.final_images, {c: obs[c].image for c in (a, b)},
                {c: d.calibration[c] for c in (a, b)}, cfg.dropoff)
        if reason is None and self.cross_view_matcher is not None:
            reason = self._cross_view(d, obs, matches, targets, clock)
        score = float(np.linalg.norm(d.waypoints - targets, axis=1).sum()) if reason is None else np.inf
        return DemoDiagnostics(d.episode, matches, targets, gaps, reason is None, reason, score)

    def _cross_view(self, d: DemoSummary, obs: dict[str, View], matches: dict[str, MatchResult],
                    targets: NDArray[np.float64], clock: dict[str, float]) -> str | None:
        assert self.cross_view_matcher is not None
        a, b = self.config.cameras
        t0 = time.perf_counter()
        if d.episode not in self._demo_cross:
            m = self.cross_view_matcher.match(self._demo_view(d, a), d.keypoints[a], self._demo_view(d, b))
            self._demo_cross[d.episode] = (
                cross_view_distance(d.waypoints, m.pixels, d.calibration[b]),
                np.linalg.norm(m.pixels - d.keypoints[b], axis=1),
            )
        m = self.cross_view_matcher.match(obs[a], matches[a].pixels, obs[b])
        scene = cross_view_distance(targets, m.pixels, obs[b].calibration)
        offset = np.linalg.norm(m.pixels - matches[b].pixels, axis=1)
        clock["matching"] += time.perf_counter() - t0
        demo_distance, demo_offset = self._demo_cross[d.episode]
        return check_cross_view(demo_distance, scene, np.abs(offset - demo_offset), self.config.limits)

    def assess(self, observation: dict[str, View], candidates: Sequence[int] | None = None
               ) -> tuple[list[DemoDiagnostics], dict[str, float]]:
        """Diagnostics of every (candidate) demo against the observation, in demo order."""
        for c in self.config.cameras:
            if c not in observation:
                raise TetherError(f"observation lacks the {c!r} camera view")
            if observation[c].calibration is None:
                raise TetherError(f"observation view {c!r} has no calibration")
        pool = self.demos if candidates is None else [d for d in self.demos if d.episode in set(candidates)]
        if not pool:
            raise TetherError(f"none of the candidate demos {list(candidates or [])} is loaded")
        clock = {"matching": 0.0, "triangulation": 0.0, "warping": 0.0}
        t0 = time.perf_counter()
        matches = self._match_all(pool, observation)
        clock["matching"] += time.perf_counter() - t0
        return [self._assess(d, observation, clock, m) for d, m in zip(pool, matches, strict=True)], clock

    def plan(self, observation: dict[str, View], candidates: Sequence[int] | None = None,
             diagnostics: Sequence[DemoDiagnostics] | None = None) -> Plan:
        """The warped plan from the best feasible demo; raises :class:`NoFeasibleDemoError`.

        ``diagnostics`` from an earlier :meth:`assess` of the same observation skip the matching.
        """
        if diagnostics is not None:
            diags = list(diagnostics)
            clock = {"matching": 0.0, "triangulation": 0.0, "warping": 0.0}
        else:
            diags, clock = self.assess(observation, candidates)
        feasible = [g for g in diags if g.feasible]
        if not feasible:
            reasons = "; ".join(f"demo {g.episode}: {g.reason}" for g in diags[:3])
            raise NoFeasibleDemoError(f"no feasible demo ({reasons})", diags)
        best = min(feasible, key=lambda g: g.score)
        demo = next(d for d in self.demos if d.episode == best.episode)
        t0 = time.perf_counter()
        res = warp_trajectory(demo.actions, demo.waypoint_idx, best.targets, retime=self.config.retime)
        clock["warping"] += time.perf_counter() - t0
        reason = check_workspace(res.actions[:, :3], self.config.limits) or check_speed(
            res.actions[:, :3], self.config.control_hz, self.config.limits
        )
        if reason is not None:
            best.feasible, best.reason, best.score = False, reason, np.inf
            others = [g for g in feasible if g is not best]
            if others:  # fall back to the next best demo
                return self.plan(observation, diagnostics=others)
            raise NoFeasibleDemoError(f"no safe plan ({reason})", diags)
        return Plan(res.actions, best.episode, res.waypoint_idx, best.targets, diags, clock)


def task_places_on_surface(task: str) -> bool:
    """Whether a known task ends by setting its object on a fixed surface, not into a container."""
    from tether.sim.tasks import TASKS

    t = TASKS.get(task)
    return t is not None and t.target in ("table", "shelf")


def observe(world: object, cameras: Sequence[str] = ("left", "right")) -> dict[str, View]:
    """Views of the simulator's current scene, with calibration and (privileged) scene state."""
    from tether.sim.world import SimWorld

    assert isinstance(world, SimWorld)
    imgs = world.render(list(cameras))
    state = {"objects": world.object_state(), "variant": world.variant,
             "roles": {"fruit": world.fruit, "container": world.container}}
    return {c: View(imgs[c], c, world.calibration(c), state) for c in cameras}
