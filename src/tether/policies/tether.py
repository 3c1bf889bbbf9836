"""The Tether policy: match, triangulate, check, select, warp.

For each candidate demo the keypoints of its initial left/right images are matched into the
current left/right images, triangulated into target waypoints W̃, and checked (ray gap, workspace,
optional cross-view consistency, drop-off). Among the feasible demos the one whose waypoints
moved least, score = Σ‖W − W̃‖, is warped onto W̃ and re-timed. A caller may move a placement
on a fixed surface elsewhere on it (``relocate``: given a demo and its warped release point it
returns another, or None and the demo is infeasible; the waypoints from the set-down on shift
there, and the demo's own drop-off spot needs no check). The plan comes with diagnostics for every
demo. It sees an :class:`~tether.world.Observation` and nothing else of the world.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numpy.typing import NDArray

from tether.correspondence.base import Matcher, MatchResult, View
from tether.correspondence.feature_cache import FeatureCache
from tether.dropoff import check_dropoffs, release_waypoints, setdown_waypoint, shift_dropoff
from tether.errors import TetherError
from tether.geometry import triangulate_midpoint
from tether.policies.base import DemoDiagnostics, NoFeasibleDemoError, Plan, PolicyConfig
from tether.safety import check_cross_view, check_ray_gaps, check_speed, check_workspace, cross_view_distance
from tether.summary import DemoSummary
from tether.warping import warp_trajectory
from tether.world import Observation

Relocate = Callable[[int, NDArray[np.float64]], NDArray[np.float64] | None]  # (demo, release xy) -> xy


class TetherPolicy:
    """Few-demo policy by correspondence-driven trajectory warping."""

    name = "tether"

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
        if len(self.config.cameras) != 2:
            raise TetherError(f"the policy triangulates from two cameras, got {self.config.cameras}")
        self._demo_cross: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        self._demo_views: dict[tuple[int, str], View] = {}
        if feature_cache is not None:
            for m in (matcher, cross_view_matcher):
                attach = getattr(m, "attach_cache", None)  # the oracle has no features to keep
                if attach is not None:
                    attach(feature_cache)

    @property
    def privileged(self) -> bool:
        """Whether a matcher it uses reads simulator truth (the oracle)."""
        return any(bool(getattr(m, "privileged", False)) for m in (self.matcher, self.cross_view_matcher)
                   if m is not None)

    def _demo_view(self, d: DemoSummary, cam: str) -> View:
        # demo images recur at every decision: worth keeping their features on disk, and one View
        # per demo image, so that its content key is computed once, not at every decision
        view = self._demo_views.get((id(d), cam))
        if view is None or view.image is not d.images[cam]:
            view = View(d.images[cam], cam, d.calibration[cam], d.origin("first"), persistent=True)
            self._demo_views[(id(d), cam)] = view
        return view

    def views(self, observation: Observation) -> dict[str, View]:
        """The policy's two camera views of an observation (a clear error when one is missing)."""
        try:
            observation.require(self.config.cameras)
        except TetherError as exc:
            raise TetherError(f"the policy cannot use this observation: {exc}") from exc
        return {c: View.of(observation, c) for c in self.config.cameras}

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
                matches: dict[str, MatchResult], check_dropoff: bool = True) -> DemoDiagnostics:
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
        if reason is None and check_dropoff and cfg.dropoff.enabled and d.final_images is not None:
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

    def assess(self, observation: Observation, candidates: Sequence[int] | None = None,
               relocate: Relocate | None = None) -> tuple[list[DemoDiagnostics], dict[str, float]]:
        """Diagnostics of every (candidate) demo against the observation, in demo order.

        With ``relocate`` each feasible demo's set-down gets its release point from it (the
        demo's own drop-off spot is not checked: the caller checks the spot it gives), and a demo
        it refuses is infeasible, so a caller picking the best k sees only demos that can place.
        """
        obs = self.views(observation)
        pool = self.demos if candidates is None else [d for d in self.demos if d.episode in set(candidates)]
        if not pool:
            raise TetherError(f"none of the candidate demos {list(candidates or [])} is loaded")
        clock = {"matching": 0.0, "triangulation": 0.0, "warping": 0.0}
        t0 = time.perf_counter()
        matches = self._match_all(pool, obs)
        clock["matching"] += time.perf_counter() - t0
        diags = [self._assess(d, obs, clock, m, relocate is None) for d, m in zip(pool, matches, strict=True)]
        if relocate is not None:
            for d, g in zip(pool, diags, strict=True):
                t = setdown_waypoint(d.actions, d.waypoint_idx)
                if not g.feasible or t is None:
                    continue
                xy = relocate(d.episode, g.targets[t, :2].copy())
                if xy is None:
                    g.feasible, g.reason, g.score = False, "no free drop-off spot near its own", np.inf
                else:
                    g.release_at = (float(xy[0]), float(xy[1]))
        return diags, clock

    def plan(self, observation: Observation, candidates: Sequence[int] | None = None,
             diagnostics: Sequence[DemoDiagnostics] | None = None, relocate: Relocate | None = None) -> Plan:
        """The warped plan from the best feasible demo; raises :class:`NoFeasibleDemoError`.

        ``diagnostics`` from an earlier :meth:`assess` of the same observation skip the matching
        (assessed with the same ``relocate``). A relocated demo's waypoints from the set-down on
        shift horizontally to its ``release_at``, which the plan keeps.
        A warped plan that breaks a limit (workspace, speed) marks its demo infeasible and the next
        best is warped; the plan keeps every demo's diagnostics and the time all of it took.
        """
        if diagnostics is not None:
            diags = list(diagnostics)
            clock = {"matching": 0.0, "triangulation": 0.0, "warping": 0.0}
        else:
            diags, clock = self.assess(observation, candidates, relocate)
        feasible = sorted((g for g in diags if g.feasible), key=lambda g: g.score)
        if not feasible:
            reasons = "; ".join(f"demo {g.episode}: {g.reason}" for g in diags[:3])
            raise NoFeasibleDemoError(f"no feasible demo ({reasons})", diags)
        reason = ""
        for best in feasible:
            demo = next(d for d in self.demos if d.episode == best.episode)
            targets = best.targets
            if best.release_at is not None:
                targets = shift_dropoff(targets, setdown_waypoint(demo.actions, demo.waypoint_idx),
                                        np.asarray(best.release_at, float))
            t0 = time.perf_counter()
            res = warp_trajectory(demo.actions, demo.waypoint_idx, targets, retime=self.config.retime)
            clock["warping"] += time.perf_counter() - t0
            why = check_workspace(res.actions[:, :3], self.config.limits) or check_speed(
                res.actions[:, :3], self.config.control_hz, self.config.limits)
            if why is None:
                return Plan(res.actions, best.episode, res.waypoint_idx, targets, diags, clock,
                            best.release_at)
            best.feasible, best.reason, best.score = False, why, np.inf
            reason = why
        raise NoFeasibleDemoError(f"no safe plan ({reason})", diags)
