"""The benchmark's ground truth: it agrees with the oracle in one world, and lifts each scene
from its own objects across variants."""

from __future__ import annotations

import numpy as np
import pytest

from tether.sim.config import load_config
from tether.sim.correspondence_truth import (
    STATIC,
    TruthMatcher,
    map_pixels,
    oracle_correspondence,
    render_truth,
    scene_state,
)
from tether.sim.layout import sample_layout
from tether.sim.world import SimWorld

TASK = "pineapple-table-bowl"


@pytest.fixture(scope="module")
def scenes():
    world = SimWorld(load_config(), cameras=["left", "right"])
    world.reset(sample_layout(world, np.random.default_rng(1), TASK))
    a = scene_state(world)
    world.reset(sample_layout(world, np.random.default_rng(2), TASK))
    b = scene_state(world)
    yield world, a, b
    world.close()


def _fruit_pixels(render, n: int = 30) -> np.ndarray:
    label = next(i for i, f in enumerate(render.objects) if f.role == "fruit")
    ys, xs = np.nonzero(render.labels == label)
    pick = np.random.default_rng(0).choice(len(xs), n, replace=False)
    return np.c_[xs[pick], ys[pick]].astype(float)


def test_map_pixels_agrees_with_the_oracle_in_one_world(scenes):
    world, a, b = scenes
    ra, rb = render_truth(world, "left", a), render_truth(world, "left", b)
    px = np.r_[_fruit_pixels(ra), [[20.0, 400.0]]]  # fruit points and one table point
    uv, vis, lab = map_pixels(ra, rb, px)
    ouv, ovis = oracle_correspondence(world, a, b, "left", px)
    assert vis.any() and lab[-1] == STATIC
    np.testing.assert_array_equal(vis, ovis)
    np.testing.assert_allclose(uv[vis], ouv[vis], atol=1e-6)
    np.testing.assert_allclose(uv[-1], px[-1], atol=1e-6)  # the table stays put


def test_rigid_truth_follows_the_turn(scenes):
    world, a, _ = scenes
    turned = {**a, "objects": {k: {**v} for k, v in a["objects"].items()}}
    q = np.asarray(a["objects"][world.fruit]["quat"])
    dq = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])  # +90 deg about z
    from tether.rotations import quat_multiply

    turned["objects"][world.fruit]["quat"] = list(quat_multiply(dq, q))
    ra, rt = render_truth(world, "left", a), render_truth(world, "left", turned)
    px = _fruit_pixels(ra)
    sym, vis, _ = map_pixels(ra, rt, px)
    rig, _, _ = map_pixels(ra, rt, px, symmetric=False)
    np.testing.assert_allclose(sym[vis], px[vis], atol=0.01)  # symmetric fruit: nothing moved
    assert np.median(np.linalg.norm(rig - px, axis=1)) > 3.0  # the textured point went round


def test_truth_matcher_lifts_the_demo_from_its_own_fruit(scenes):
    """A pineapple pixel above a strawberry's top still lands on the strawberry."""
    from tether.correspondence.base import View

    world, a, _ = scenes
    straw = SimWorld(load_config(), variant="strawberry", cameras=["left", "right"])
    try:
        straw.reset(sample_layout(straw, np.random.default_rng(3), TASK))
        tstate = scene_state(straw)
        ra = render_truth(world, "left", a)
        px = _fruit_pixels(ra, 60)
        cal = world.calibration("left")
        blank = np.zeros((cal.height, cal.width, 3), np.uint8)
        res = TruthMatcher(straw).match(View(blank, "left", cal, a), px, View(blank, "left", cal, tstate))
        rt = render_truth(straw, "left", tstate)
        fruit = next(i for i, f in enumerate(rt.objects) if f.role == "fruit")
        seen = res.confidence > 0
        assert seen.mean() > 0.3
        ys, xs = np.nonzero(rt.labels == fruit)
        gap = np.min(np.linalg.norm(res.pixels[seen][:, None] - np.c_[xs, ys][None], axis=2), axis=1)
        assert np.mean(gap < 3.0) > 0.9  # on the strawberry or at its outline (another shape)
        # the oracle used to lift them from the strawberry posed as the pineapple was (many fell
        # through to the table and stayed put); it now lifts each view from its own objects
        ouv, ovis = oracle_correspondence(straw, a, tstate, "left", px)
        np.testing.assert_array_equal(ovis, seen)
        np.testing.assert_allclose(ouv[seen], res.pixels[seen], atol=1e-6)
    finally:
        straw.close()
