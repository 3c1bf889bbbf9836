"""Spread drop-offs: the region of the demos' spots, free spots, even filling, and the waypoint shift."""

import numpy as np
import pytest

from tether.dropoff import grasp_waypoints, shift_dropoff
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
    np.testing.assert_allclose(region.lo, [0.50, -0.31])
    np.testing.assert_allclose(region.hi, [0.58, -0.22])
    np.testing.assert_allclose(region.release_point(np.array([0.52, -0.25])), [0.44, -0.25])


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
    outside = np.array([0.6, -0.25])  # the demo's own spot beyond the zone: only it is left
    np.testing.assert_allclose(choose_spot(BOX, [], [], rng, near=(outside, 0.05)), outside)
    assert choose_spot(BOX, [], [(outside, 0.1)], rng, near=(outside, 0.05)) is None


def test_shift_moves_every_waypoint_from_the_release_on_and_keeps_heights():
    targets = np.array([[0.7, 0.2, 0.2], [0.45, -0.25, 0.06], [0.45, -0.25, 0.15]])
    out = shift_dropoff(targets, [1], np.array([0.41, -0.3]))
    np.testing.assert_allclose(out[0], targets[0])
    np.testing.assert_allclose(out[1], [0.41, -0.3, 0.06])
    np.testing.assert_allclose(out[2], [0.41, -0.3, 0.15])
    np.testing.assert_allclose(shift_dropoff(targets, [], np.array([0.0, 0.0])), targets)


def test_shift_names_a_bad_spot():
    with pytest.raises(ValueError, match="place_at"):
        shift_dropoff(np.zeros((2, 3)), [1], np.array([np.nan, 0.0]))
