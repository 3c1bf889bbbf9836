"""Spread drop-offs: the region of the demos' spots, free spots, even filling, and the waypoint shift."""

import numpy as np
import pytest

from tether.dropoff import grasp_waypoints, setdown_waypoint, shift_dropoff
from tether.perception.cell import Zone
from tether.play.spread import DropoffRegion, SpreadConfig, choose_spot, dropoff_region
from tether.summary import DemoSummary


def _demo(episode: int, grasp, release) -> DemoSummary:
    W = np.array([grasp, release], float)
    acts = np.c_[np.tile([0.4, 0.0, 0.3], (30, 1)), np.tile([0, 1.0, 0, 0], (30, 1)), np.zeros(30)]
    acts[10:20, 7] = 1.0  # closed from the grasp (10) to the release (20)
    return DemoSummary(episode=episode, task="bowl-shelf-table", images={}, calibration={},
                       waypoint_idx=np.array([10, 20]), waypoints=W, keypoints={}, actions=acts,
                       source=f"mem#{episode}")


BOX = DropoffRegion(np.array([0.4, -0.3]), np.array([0.5, -0.2]), np.array([0.05, 0.0]))


def test_the_region_is_spanned_by_the_object_at_the_release_spots():
    demos = [_demo(0, [0.7, 0.1, 0.2], [0.42, -0.31, 0.05]), _demo(1, [0.75, 0.3, 0.2], [0.5, -0.22, 0.05]),
             _demo(2, [0.72, 0.2, 0.2], [0.45, -0.25, 0.05])]
    located = [(np.array([0.08, 0.0]), 0.05), (np.array([0.06, 0.01]), 0.05),
               (np.array([0.2, -0.1]), 0.05)]  # one outlier
    region = dropoff_region(demos, located)
    np.testing.assert_allclose(region.offset, [0.08, 0.0])  # the median
    assert set(region.offsets) == {0, 1}  # the outlier's own offset is not trusted
    np.testing.assert_allclose(region.lo, [0.50, -0.31])  # 0.42 + 0.08, demo 0
    np.testing.assert_allclose(region.hi, [0.56, -0.21])  # 0.5 + 0.06, -0.22 + 0.01, demo 1
    np.testing.assert_allclose(region.release_point(np.array([0.52, -0.25])), [0.44, -0.25])
    np.testing.assert_allclose(region.release_point(np.array([0.52, -0.25]), 1), [0.46, -0.26])
    np.testing.assert_allclose(region.spot_of(np.array([0.46, -0.26]), 1), [0.52, -0.25])
    np.testing.assert_allclose(region.offset_of(2), [0.08, 0.0])


def test_a_zone_of_the_cell_is_the_region():
    demos = [_demo(0, [0.4, -0.3, 0.05], [0.70, 0.10, 0.25]),
             _demo(1, [0.45, -0.25, 0.05], [0.74, 0.30, 0.25])]
    zone = Zone("table", "container", (0.36, 0.56), (-0.36, -0.2))
    region = dropoff_region(demos[:1], [(np.array([0.06, 0.03]), 0.07)], zone)  # one demo is enough
    np.testing.assert_allclose([*region.lo, *region.hi], [0.36, -0.36, 0.56, -0.2])
    np.testing.assert_allclose(region.offset, [0.06, 0.03])
    assert dropoff_region(demos, [None, None], zone) is None  # no offset: no release point


def test_grasps_and_releases_are_where_the_gripper_closes_and_opens():
    d = _demo(0, [0.7, 0.1, 0.2], [0.42, -0.31, 0.05])
    assert grasp_waypoints(d.actions, d.waypoint_idx) == [0]
    assert setdown_waypoint(d.actions, d.waypoint_idx) == 1


def test_the_set_down_is_the_last_release_after_a_regrasp():
    g = np.array([1, 1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0], float)  # starts closed, a failed grasp, the set-down
    actions = np.c_[np.zeros((12, 7)), g]
    idx = np.flatnonzero(np.diff(g) != 0) + 1  # [2, 4, 6, 8, 10]
    assert setdown_waypoint(actions, idx) == 4
    targets = np.arange(15, dtype=float).reshape(5, 3)
    out = shift_dropoff(targets, 4, np.array([0.0, 0.0]))
    np.testing.assert_allclose(out[:4], targets[:4])  # the failed grasp's waypoints stay
    np.testing.assert_allclose(out[4], [0.0, 0.0, 14.0])


def test_no_region_from_one_demo_from_spots_on_a_line_or_without_offsets():
    one = [_demo(0, [0.7, 0.1, 0.2], [0.42, -0.31, 0.05])]
    assert dropoff_region(one, [(np.zeros(2), 0.05)]) is None
    line = [_demo(i, [0.7, 0.1, 0.2], [0.42 + 0.02 * i, -0.3, 0.05]) for i in range(3)]
    assert dropoff_region(line, [(np.zeros(2), 0.05)] * 3) is None
    spread = [_demo(i, [0.7, 0.1, 0.2], [0.42 + 0.02 * i, -0.3 + 0.01 * i, 0.05]) for i in range(3)]
    assert dropoff_region(spread, [None, None, None]) is None  # vision never found the object


def test_spots_lie_in_the_box_and_clear_of_the_other_objects():
    rng = np.random.default_rng(0)
    fruit = [0.45, -0.25, 0.05]
    for _ in range(50):
        s = choose_spot(BOX, [], [(fruit, 0.04)], rng)
        assert s is not None and np.all(s >= BOX.lo) and np.all(s <= BOX.hi)
        assert np.linalg.norm(s - np.array(fruit[:2])) >= 0.04


def test_no_spot_when_an_object_covers_the_box():
    spot = choose_spot(BOX, [], [([0.45, -0.25], 0.5)], np.random.default_rng(0))
    assert spot is None


def test_best_candidate_fills_the_box_more_evenly_than_uniform_draws():
    """Largest empty gap after 30 choices: best-candidate leaves smaller holes than uniform."""
    grid = np.stack(np.meshgrid(np.linspace(0.4, 0.5, 21), np.linspace(-0.3, -0.2, 21)), -1).reshape(-1, 2)

    def worst_gap(candidates: int, seed: int) -> float:
        rng, used = np.random.default_rng(seed), []
        for _ in range(30):
            used.append(choose_spot(BOX, used, [], rng, SpreadConfig(candidates=candidates)))
        return float(np.linalg.norm(grid[:, None] - np.array(used)[None], axis=2).min(axis=1).max())

    spread = np.mean([worst_gap(8, s) for s in range(10)])
    uniform = np.mean([worst_gap(1, s) for s in range(10)])
    assert spread < 0.8 * uniform


def test_near_keeps_the_spot_within_the_shift_of_the_demo_own():
    rng = np.random.default_rng(1)
    own = np.array([0.49, -0.21])
    for _ in range(30):
        s = choose_spot(BOX, [[0.41, -0.29]], [], rng, near=(own, 0.03))
        assert np.linalg.norm(s - own) <= 0.03 + 1e-9 and np.all(s >= BOX.lo) and np.all(s <= BOX.hi)
    inside = np.array([0.45, -0.25])
    np.testing.assert_allclose(choose_spot(BOX, [], [], rng, near=(inside, 0.0)), inside)  # no room: its own
    assert choose_spot(BOX, [], [(inside, 0.1)], rng, near=(inside, 0.05)) is None  # the fruit is there
    far = np.array([0.6, -0.25])  # the demo's own spot 10 cm beyond the zone: no spot at all
    assert choose_spot(BOX, [], [], rng, near=(far, 0.05)) is None


def test_shift_moves_every_waypoint_from_the_release_on_and_keeps_heights():
    targets = np.array([[0.7, 0.2, 0.2], [0.45, -0.25, 0.06], [0.45, -0.25, 0.15]])
    out = shift_dropoff(targets, 1, np.array([0.41, -0.3]))
    np.testing.assert_allclose(out[0], targets[0])
    np.testing.assert_allclose(out[1], [0.41, -0.3, 0.06])
    np.testing.assert_allclose(out[2], [0.41, -0.3, 0.15])
    np.testing.assert_allclose(shift_dropoff(targets, None, np.array([0.0, 0.0])), targets)


def test_shift_names_a_bad_spot():
    with pytest.raises(ValueError, match="place_at"):
        shift_dropoff(np.zeros((2, 3)), 1, np.array([np.nan, 0.0]))


class _Vision:
    """A stand-in estimator: the bowl and the pineapple where the test puts them."""

    def __init__(self, bowl, fruit, zone) -> None:
        from types import SimpleNamespace

        from tether.perception.cell import CellLayout, Surface

        self.bowl, self.fruit = bowl, fruit
        table = Surface("table", 0.0, (0.2, 1.0), (-0.6, 0.6))
        self.setup = SimpleNamespace(layout=CellLayout((table,), (0.3, 0.7), (-0.4, 0.4), zones=(zone,)))

    def _objects(self, bowl):
        from tether.perception.estimator import ObjectEstimate, SceneEstimate

        def est(role, xy, r):
            return ObjectEstimate(role, True, {}, (xy[0], xy[1], 0.0), 0.05, 0.05, r, "table", True, True,
                                  True)

        return SceneEstimate("f", {"container": est("container", bowl, 0.07),
                                   "fruit": est("fruit", self.fruit, 0.03)})

    def estimate(self, observation):
        return self._objects(self.bowl)

    def estimate_images(self, images, frame_id=""):
        return self._objects(images["where"])  # the bowl where the demo's first view had it


def _spreader(fruit=(0.45, 0.0)):
    from tether.play.spread import DropoffSpreader
    from tether.tasks import TaskLibrary

    zone = Zone("table", "container", (0.36, 0.56), (-0.36, -0.2))
    demos = []
    for i, (grasp, release) in enumerate([((0.70, 0.10, 0.2), (0.40, -0.32, 0.05)),
                                          ((0.72, 0.30, 0.2), (0.45, -0.30, 0.05))]):
        d = _demo(i, grasp, release)
        d.images["where"] = (grasp[0] + 0.07, grasp[1])  # the bowl's centre 7 cm beyond the rim grasp
        demos.append(d)
    vision = _Vision((0.72, 0.2), fruit, zone)
    return DropoffSpreader(vision, TaskLibrary.default(), {"bowl-shelf-table": demos}, seed=0), demos


def test_relocation_keeps_near_the_demo_own_spot_and_learns_from_used_spots():
    from tether.play.record import ActStep, AttemptRecord, PlanStep

    spreader, _ = _spreader()
    assert not spreader.applies("bowl-table-shelf")  # onto the shelf: the demos' own spots
    relocate = spreader.relocator(5, None, "bowl-shelf-table", [])
    own_release = np.array([0.40, -0.32])
    release = relocate(0, own_release)
    spot = np.array(spreader.spot("bowl-shelf-table", 0, release))
    np.testing.assert_allclose(spot - release, [0.07, 0.0])  # the object's centre, not the gripper
    assert np.linalg.norm(spot - (own_release + [0.07, 0.0])) <= 0.05 + 1e-9
    np.testing.assert_allclose(relocate(0, own_release), release)  # the same draws on a retry
    # a spot used before pushes the next choice away from it
    act = ActStep("bowl-shelf-table", "sift", False, place_at=tuple(spot))
    plan = PlanStep("bowl-shelf-table", ("bowl-shelf-table",), "vision", False)
    rec = AttemptRecord(0, plan, act, None, None, "none", False)
    nxt = spreader.relocator(5, None, "bowl-shelf-table", [rec])(0, own_release)
    again = spreader.spot("bowl-shelf-table", 0, nxt)
    assert np.linalg.norm(np.array(again) - spot) > 0.01


def test_relocation_is_refused_when_the_fruit_stands_on_every_spot_near():
    spreader, _ = _spreader(fruit=(0.47, -0.32))  # where demo 0 would set the bowl down
    relocate = spreader.relocator(5, None, "bowl-shelf-table", [])
    assert relocate(0, np.array([0.40, -0.32])) is None
