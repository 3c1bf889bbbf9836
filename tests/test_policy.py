"""Selection, feasibility and warping inside the Tether policy, with a scripted matcher."""

import numpy as np
import pytest

from tether.correspondence.base import MatchResult, View
from tether.geometry import CameraCalibration, intrinsics_from_fovy, look_at, project
from tether.policies import NoFeasibleDemoError, TetherPolicy
from tether.summary import DemoSummary
from tether.world import Observation, RobotState

K = intrinsics_from_fovy(50.0, 640, 480)
CAMS = {
    "left": CameraCalibration("left", K, look_at([0.05, 0.8, 0.7], [0.6, 0.0, 0.1]), 640, 480),
    "right": CameraCalibration("right", K, look_at([0.05, -0.8, 0.7], [0.6, 0.1, 0.1]), 640, 480),
}
IMG = np.zeros((480, 640, 3), np.uint8)


def _demo(episode: int, W: np.ndarray) -> DemoSummary:
    n = 40
    pos = np.vstack([np.linspace([0.4, 0, 0.4], W[0], 15), np.linspace(W[0], W[1], 15),
                     np.linspace(W[1], [0.45, 0.1, 0.35], n - 30)])
    acts = np.c_[pos, np.tile([0, 1, 0, 0], (n, 1)), np.zeros(n)]
    acts[15:30, 7] = 1.0
    idx = np.array([15, 30])
    acts[idx, :3] = W
    return DemoSummary(
        episode=episode, task="pineapple-table-bowl",
        images={c: IMG for c in CAMS}, calibration=dict(CAMS),
        waypoint_idx=idx, waypoints=W.copy(),
        keypoints={c: project(CAMS[c], W)[0] for c in CAMS}, actions=acts, source=f"mem#{episode}",
    )


def _episode_of(view: View) -> int:
    """The demo a view shows, from its provenance (``mem#<episode>@first``)."""
    return int(view.origin.split("#")[1].split("@")[0])


class ScriptedMatcher:
    """Sends each demo's keypoints to the projections of chosen 3-D targets (per demo)."""

    name = "scripted"
    privileged = False

    def __init__(self, targets: dict[int, np.ndarray], corrupt_right: set[int] = frozenset()) -> None:
        self.targets = targets
        self.corrupt_right = corrupt_right
        self.current = -1

    def match(self, source: View, pixels, target: View) -> MatchResult:
        ep = _episode_of(source)
        uv = project(CAMS[target.camera], self.targets[ep])[0]
        if target.camera == "right" and ep in self.corrupt_right:
            uv = uv + np.array([0.0, 120.0])  # rays no longer meet
        return MatchResult(uv, np.ones(len(uv)))


def _policy(demos, matcher):
    return TetherPolicy(demos, matcher)


ROBOT = RobotState(np.array([0.4, 0, 0.4]), np.array([0, 1.0, 0, 0]), 0.08, False, np.zeros(7))
OBS = Observation({c: IMG for c in CAMS}, dict(CAMS), ROBOT, 0.0, "scene:0")
W0 = np.array([[0.45, -0.1, 0.04], [0.5, 0.05, 0.07]])


def test_selects_the_feasible_demo_that_moved_least():
    demos = [_demo(0, W0), _demo(1, W0 + [0.05, 0, 0]), _demo(2, W0 + [0.1, 0.1, 0])]
    scene = W0 + [0.09, 0.09, 0.0]  # closest to demo 2, then demo 1
    matcher = ScriptedMatcher({0: scene, 1: scene, 2: scene}, corrupt_right={2})
    plan = _policy(demos, matcher).plan(OBS)
    assert plan.source == 1
    d2 = next(g for g in plan.diagnostics if g.episode == 2)
    assert not d2.feasible and "rays miss" in d2.reason and np.isinf(d2.score)
    assert np.allclose(plan.targets, scene, atol=1e-6)
    assert np.allclose(plan.actions[plan.waypoint_idx, :3], scene, atol=1e-6)
    scores = {g.episode: g.score for g in plan.diagnostics}
    assert scores[1] < scores[0]


def test_candidate_subset_restricts_selection():
    demos = [_demo(0, W0), _demo(1, W0 + [0.05, 0, 0])]
    scene = W0 + [0.05, 0, 0]
    plan = _policy(demos, ScriptedMatcher({0: scene, 1: scene})).plan(OBS, candidates=[0])
    assert plan.source == 0 and len(plan.diagnostics) == 1


def test_plan_from_earlier_diagnostics_matches_nothing_again():
    demos = [_demo(0, W0), _demo(1, W0 + [0.05, 0, 0])]
    scene = W0 + [0.05, 0, 0]
    matcher = ScriptedMatcher({0: scene, 1: scene})
    policy = _policy(demos, matcher)
    diags, _ = policy.assess(OBS)
    calls = []
    matcher.match = lambda *a: calls.append(a)  # any further matching would be recorded
    plan = policy.plan(OBS, diagnostics=diags)
    assert plan.source == 1 and not calls
    assert np.allclose(plan.targets, scene, atol=1e-6)


def test_all_infeasible_raises_with_reasons():
    demos = [_demo(0, W0), _demo(1, W0)]
    matcher = ScriptedMatcher({0: W0, 1: W0}, corrupt_right={0, 1})
    with pytest.raises(NoFeasibleDemoError) as err:
        _policy(demos, matcher).plan(OBS)
    assert len(err.value.diagnostics) == 2
    assert all(not g.feasible for g in err.value.diagnostics)


def test_targets_outside_workspace_are_rejected():
    demos = [_demo(0, W0)]
    far = W0 + [0.0, 0.0, -0.5]  # below the table
    with pytest.raises(NoFeasibleDemoError, match="outside the workspace"):
        _policy(demos, ScriptedMatcher({0: far})).plan(OBS)


def test_missing_view_is_a_clear_error():
    demos = [_demo(0, W0)]
    with pytest.raises(Exception, match="lacks the 'right' camera"):
        _policy(demos, ScriptedMatcher({0: W0})).plan(
            Observation({"left": IMG}, {"left": CAMS["left"]}, ROBOT, 0.0, "scene:1"))


class CrossViewMatcher:
    """Left → right matches: finds the known 3-D point a left pixel shows, projects it into the
    right view, and adds ``off`` pixels of error in the scene (not in the demo's views)."""

    name = "crossview"
    privileged = False

    def __init__(self, points: np.ndarray, off: float = 0.0) -> None:
        self.points, self.off = points, off

    def match(self, source: View, pixels, target: View) -> MatchResult:
        left = project(CAMS[source.camera], self.points)[0]
        nearest = [int(np.argmin(np.linalg.norm(left - p, axis=1))) for p in np.asarray(pixels)]
        off = 0.0 if source.origin.startswith("mem#") else self.off  # error only in the scene
        uv = project(CAMS[target.camera], self.points[nearest])[0] + np.array([0.0, off])
        return MatchResult(uv, np.ones(len(uv)))


def test_cross_view_check_rejects_inconsistent_matches():
    demos = [_demo(0, W0)]
    scene = W0 + np.array([0.05, 0.0, 0.0])
    known = np.vstack([W0, scene])
    policy = _policy(demos, ScriptedMatcher({0: scene}))
    policy.cross_view_matcher = CrossViewMatcher(known)
    assert policy.plan(OBS).source == 0
    policy = _policy(demos, ScriptedMatcher({0: scene}))
    policy.cross_view_matcher = CrossViewMatcher(known, off=60.0)
    with pytest.raises(NoFeasibleDemoError, match="cross-view"):
        policy.plan(OBS)


class CachingScripted(ScriptedMatcher):
    """Records which views the policy marks persistent, and the cache it is given."""

    def __init__(self, targets: dict[int, np.ndarray]) -> None:
        super().__init__(targets)
        self.cache = None
        self.seen: list[tuple[bool, bool]] = []

    def attach_cache(self, cache) -> None:
        self.cache = cache

    def match(self, source: View, pixels, target: View) -> MatchResult:
        self.seen.append((source.persistent, target.persistent))
        return super().match(source, pixels, target)


def test_demo_views_are_persistent_and_the_matcher_gets_the_cache(tmp_path):
    from tether.correspondence.feature_cache import FeatureCache

    cache = FeatureCache(tmp_path)
    matcher = CachingScripted({0: W0})
    demos = [_demo(0, W0)]
    TetherPolicy(demos, matcher, feature_cache=cache).plan(OBS)
    assert matcher.cache is cache
    assert matcher.seen and all(s == (True, False) for s in matcher.seen)  # demo → live scene
    # a matcher without features (the oracle) is left alone
    TetherPolicy(demos, ScriptedMatcher({0: W0}), feature_cache=cache).plan(OBS)


def test_each_demo_image_is_one_view_across_decisions():
    """The same View object reaches the matcher at every decision (its content key is hashed once);
    a demo whose image was replaced gets a new one."""
    sources: list[View] = []

    class Recording(ScriptedMatcher):
        def match(self, source, pixels, target):
            sources.append(source)
            return super().match(source, pixels, target)

    demos = [_demo(0, W0), _demo(1, W0 + 0.01)]
    policy = TetherPolicy(demos, Recording({0: W0, 1: W0 + 0.01}))
    policy.plan(OBS)
    first = {(_episode_of(v), v.camera): v for v in sources}
    sources.clear()
    policy.plan(OBS)
    assert len(first) == 4 and all(first[(_episode_of(v), v.camera)] is v for v in sources)
    demos[0].images["left"] = IMG.copy()
    sources.clear()
    policy.plan(OBS)
    fresh = [v for v in sources if _episode_of(v) == 0 and v.camera == "left"]
    assert fresh and fresh[0] is not first[(0, "left")] and fresh[0].image is demos[0].images["left"]


def test_fallback_after_a_limit_keeps_every_diagnostic_and_the_time_spent():
    """The best warped plan breaks a limit: the next best is used, and the plan still reports all
    demos' diagnostics and the matching time of the first assessment."""
    import time as _time

    demos = [_demo(0, W0), _demo(1, W0 + [0.05, 0, 0])]
    scene = W0 + [0.05, 0, 0]  # demo 1 moved least
    matcher = ScriptedMatcher({0: scene, 1: scene})
    policy = _policy(demos, matcher)
    slow = matcher.match

    def match(*a):  # every match takes a moment, so matching time is measurable
        _time.sleep(0.002)
        return slow(*a)

    matcher.match = match
    # demo 1 ends far outside the workspace once warped: its plan fails the limit check
    demos[1].actions[-3:, 2] = 1.6
    plan = policy.plan(OBS)
    assert plan.source == 0
    assert {g.episode for g in plan.diagnostics} == {0, 1}
    d1 = next(g for g in plan.diagnostics if g.episode == 1)
    assert not d1.feasible and "outside the workspace" in d1.reason
    assert plan.timings["matching"] >= 4 * 0.002 * 0.9  # 2 demos × 2 views, not reset by the fallback


class SpyMatcher(ScriptedMatcher):
    """Keeps every view the policy hands it."""

    def __init__(self, targets):
        super().__init__(targets)
        self.views = []

    def match(self, source, pixels, target):
        self.views += [source, target]
        return super().match(source, pixels, target)


def test_a_non_privileged_matcher_sees_images_calibrations_and_provenance_only():
    import dataclasses

    spy = SpyMatcher({0: W0})
    TetherPolicy([_demo(0, W0)], spy).plan(OBS)
    assert spy.views
    assert {f.name for f in dataclasses.fields(View)} == {"image", "camera", "calibration", "origin",
                                                          "persistent"}
    for v in spy.views:
        assert isinstance(v.image, np.ndarray) and isinstance(v.origin, str)
        assert v.calibration is CAMS[v.camera] or np.allclose(v.calibration.K, CAMS[v.camera].K)


def test_only_privileged_policies_receive_the_truth_handle():
    from tether.errors import TetherError
    from tether.policies import _FACTORIES, NEEDS_MATCHER, PRIVILEGED, make_policy, register_policy

    seen = {}

    def factory(name):
        def build(demos, **kw):
            seen[name] = kw
            return object()
        return build

    truth = object()
    try:
        register_policy("test-plain", factory("plain"))
        register_policy("test-priv", factory("priv"), privileged=True)
        make_policy("test-plain", [object()], truth=truth, config=None)
        make_policy("test-priv", [object()], truth=truth)
        assert "truth" not in seen["plain"] and seen["plain"] == {"config": None}
        assert seen["priv"]["truth"] is truth
        with pytest.raises(TetherError, match="privileged"):
            make_policy("test-priv", [object()])
    finally:
        for n in ("test-plain", "test-priv"):
            _FACTORIES.pop(n, None)
            NEEDS_MATCHER.discard(n)
            PRIVILEGED.discard(n)


def test_relocate_moves_the_drop_off_and_skips_the_demo_spot_check(monkeypatch):
    import dataclasses

    import tether.policies.tether as tp
    from tether.dropoff import DropoffConfig
    from tether.policies import PolicyConfig

    demos = [dataclasses.replace(_demo(i, W0 + [0.05 * i, 0, 0]), final_images={c: IMG for c in CAMS})
             for i in range(2)]
    cfg = PolicyConfig(dropoff=DropoffConfig(enabled=True))
    policy = TetherPolicy(demos, ScriptedMatcher({0: W0, 1: W0}), cfg)  # demo 0 moved least
    monkeypatch.setattr(tp, "check_dropoffs", lambda *a: "occupied")
    with pytest.raises(NoFeasibleDemoError, match="occupied"):
        policy.plan(OBS)  # the demos' own spots are checked ...
    spot = np.array([0.46, 0.12])
    asked = []

    def relocate(episode, release):
        asked.append((episode, release))
        return spot

    plan = policy.plan(OBS, relocate=relocate)  # ... a relocated spot is the caller's to check
    assert plan.source == 0 and plan.release_at == (0.46, 0.12)
    assert [e for e, _ in asked] == [0, 1]  # every feasible demo is relocated when assessed
    np.testing.assert_allclose(asked[0][1], W0[1, :2], atol=1e-6)  # given the warped demo's own release
    np.testing.assert_allclose(plan.targets[0], W0[0], atol=1e-6)  # the grasp stays
    np.testing.assert_allclose(plan.targets[1], [*spot, W0[1, 2]], atol=1e-6)
    np.testing.assert_allclose(plan.actions[plan.waypoint_idx[1], :3], plan.targets[1], atol=1e-6)
    shift = np.r_[spot - W0[1, :2], 0.0]
    np.testing.assert_allclose(plan.actions[-1, :3], demos[0].actions[-1, :3] + shift, atol=1e-6)
    # no spot for the best demo: it is infeasible and the next one is relocated
    plan = policy.plan(OBS, relocate=lambda episode, r: None if episode == 0 else spot)
    assert plan.source == 1 and plan.release_at == (0.46, 0.12)
    assert next(g for g in plan.diagnostics if g.episode == 0).reason == "no free drop-off spot near its own"
