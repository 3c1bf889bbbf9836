from itertools import pairwise

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tether.warping import arc_length, interpolation_alpha, warp_positions, warp_trajectory


def _demo(n: int = 60, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A pick-and-place-like path: down, close, up and across, down, open, up."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n)
    pos = np.c_[0.4 + 0.3 * t, -0.2 + 0.4 * t**2, 0.3 - 0.25 * np.sin(np.pi * t * 2) ** 2]
    pos += rng.normal(0, 0.002, pos.shape)
    quat = np.tile([0.0, 1.0, 0.0, 0.0], (n, 1))
    grip = np.zeros(n)
    k1, k2 = n // 4, 3 * n // 4
    grip[k1:k2] = 1.0
    return np.c_[pos, quat, grip], np.array([k1, k2])


vec3 = arrays(np.float64, 3, elements=st.floats(-0.2, 0.2))


def test_zero_displacement_gives_the_demo_back():
    acts, idx = _demo()
    res = warp_trajectory(acts, idx, acts[idx, :3])
    assert res.actions.shape == acts.shape
    assert np.allclose(res.actions, acts, atol=1e-9)
    assert np.array_equal(res.waypoint_idx, idx)


@settings(max_examples=40, deadline=None)
@given(vec3)
def test_constant_displacement_translates_after_the_start(d):
    acts, idx = _demo()
    out = warp_positions(acts[:, :3], idx, acts[idx, :3] + d)
    k1 = idx[0]
    assert np.allclose(out[k1:], acts[k1:, :3] + d, atol=1e-9)
    assert np.allclose(out[0], acts[0, :3])  # the start pose is not moved


@settings(max_examples=40, deadline=None)
@given(vec3, vec3)
def test_warped_waypoints_land_on_targets(d1, d2):
    acts, idx = _demo()
    targets = acts[idx, :3] + np.vstack([d1, d2])
    for retime in (False, True):
        res = warp_trajectory(acts, idx, targets, retime=retime)
        assert np.allclose(res.actions[res.waypoint_idx, :3], targets, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (20, 3), elements=st.floats(-1, 1)), vec3, vec3)
def test_alpha_stays_in_unit_interval(points, a, b):
    alpha = interpolation_alpha(points, a, b)
    assert np.all(alpha >= 0) and np.all(alpha <= 1)


def test_alpha_is_zero_and_one_at_the_ends():
    a, b = np.zeros(3), np.array([1.0, 0, 0])
    assert np.allclose(interpolation_alpha([a, b, [0.5, 0.3, 0]], a, b), [0, 1, 0.5])


@settings(max_examples=30, deadline=None)
@given(vec3, vec3)
def test_retiming_keeps_speed_and_toggles(d1, d2):
    acts, idx = _demo()
    targets = acts[idx, :3] + np.vstack([d1, d2])
    res = warp_trajectory(acts, idx, targets)
    plain = warp_trajectory(acts, idx, targets, retime=False)
    # same number and order of gripper toggles, at the waypoints
    toggles = np.flatnonzero(np.diff(res.actions[:, 7]) != 0) + 1
    assert np.array_equal(toggles, res.waypoint_idx)
    # mean speed per segment matches the demo's within discretisation
    cuts = [0, *idx, len(acts) - 1]
    new_cuts = [0, *res.waypoint_idx, len(res.actions) - 1]
    for (a, b), (na, nb) in zip(pairwise(cuts), pairwise(new_cuts), strict=True):
        demo_speed = arc_length(acts[a : b + 1, :3])[-1] / (b - a)
        new_speed = arc_length(res.actions[na : nb + 1, :3])[-1] / (nb - na)
        warped_len = arc_length(plain.actions[a : b + 1, :3])[-1]
        assert abs(new_speed - demo_speed) <= demo_speed * 0.5 / (nb - na) + warped_len * 0.02 + 1e-6
