"""The shared ground truth (tether.sim.correspondence_truth) and the oracle built on it: points
follow their object, the table stays put, and a scene of other objects (a pineapple demo behind a
strawberry trial) is lifted from its own objects."""

from __future__ import annotations

import numpy as np
import pytest

from data_helpers import make_episode
from tether.correspondence.base import View
from tether.correspondence.registry import make_matcher
from tether.data import EpisodeDataset
from tether.errors import SimError
from tether.rotations import quat_multiply
from tether.sim.config import load_config
from tether.sim.correspondence_truth import (
    NOTHING,
    STATIC,
    SceneRenderer,
    map_pixels,
    render_truth,
)
from tether.sim.layout import sample_layout
from tether.sim.truth import SceneRecord
from tether.sim.world import SimWorld

TASK = "pineapple-table-bowl"


@pytest.fixture(scope="module")
def scenes():
    world = SimWorld(load_config(), cameras=["left", "right"])
    world.reset(sample_layout(world, np.random.default_rng(1), TASK))
    a = world.truth.scene()
    world.reset(sample_layout(world, np.random.default_rng(2), TASK))
    b = world.truth.scene()
    yield world, a, b
    world.close()


def _role_pixels(render, role: str, n: int = 30) -> np.ndarray:
    label = next(i for i, f in enumerate(render.objects) if f.role == role)
    ys, xs = np.nonzero(render.labels == label)
    pick = np.random.default_rng(0).choice(len(xs), n, replace=False)
    return np.c_[xs[pick], ys[pick]].astype(float)


def _on(render, role: str, uv: np.ndarray, tol: float) -> np.ndarray:
    label = next(i for i, f in enumerate(render.objects) if f.role == role)
    ys, xs = np.nonzero(render.labels == label)
    return np.min(np.linalg.norm(uv[:, None] - np.c_[xs, ys][None], axis=2), axis=1) <= tol


def test_points_follow_their_object_and_the_table_stays_put(scenes):
    world, a, b = scenes
    ra, rb = render_truth(world.truth, "left", a), render_truth(world.truth, "left", b)
    assert (ra.labels == STATIC).any() and {f.role for f in ra.objects} == {"fruit", "container"}
    px = np.r_[_role_pixels(ra, "fruit"), _role_pixels(ra, "container"), [[20.0, 400.0]]]
    uv, vis, lab = map_pixels(ra, rb, px)
    assert lab[-1] == STATIC and vis[-1]
    np.testing.assert_allclose(uv[-1], px[-1], atol=1e-6)
    assert vis[:30].mean() > 0.5 and vis[30:60].mean() > 0.5
    assert _on(rb, "fruit", uv[:30][vis[:30]], 1.5).all()
    assert _on(rb, "container", uv[30:60][vis[30:60]], 1.5).all()


def test_rigid_truth_follows_the_turn(scenes):
    world, a, _ = scenes
    objs = {k: dict(v) for k, v in a.objects.items()}
    dq = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])  # +90 deg about z
    objs[world.fruit]["quat"] = list(quat_multiply(dq, np.asarray(objs[world.fruit]["quat"])))
    turned = SceneRecord(objs, a.roles)
    ra, rt = render_truth(world.truth, "left", a), render_truth(world.truth, "left", turned)
    px = _role_pixels(ra, "fruit")
    sym, vis, _ = map_pixels(ra, rt, px)
    rig, _, _ = map_pixels(ra, rt, px, symmetric=False)
    np.testing.assert_allclose(sym[vis], px[vis], atol=0.01)  # symmetric fruit: nothing moved
    assert np.median(np.linalg.norm(rig - px, axis=1)) > 3.0  # the textured point went round


def test_a_pixel_that_shows_nothing_has_no_correspondence(scenes):
    world, a, b = scenes
    ra, rb = render_truth(world.truth, "left", a), render_truth(world.truth, "left", b)
    labels = ra.labels.copy()
    labels[0, 0] = NOTHING
    blank = type(ra)(ra.camera, ra.calibration, ra.depth, labels, ra.objects)
    _, vis, lab = map_pixels(blank, rb, [[0.0, 0.0]])
    assert lab[0] == NOTHING and not vis[0]


def test_render_truth_refuses_a_scene_of_other_objects(scenes):
    world, a, _ = scenes
    with pytest.raises(SimError, match="SceneRenderer"):
        render_truth(world.truth, "left", SceneRecord(a.objects, {"fruit": "apple", "container": "bowl"}))


def _demo_dataset(tmp_path, scene: SceneRecord) -> str:
    """A one-episode dataset whose metadata says which scene it started from (as sim demos do)."""
    root = tmp_path / "demo"
    ep = make_episode(0)
    ep.metadata = {"initial_objects": scene.objects, "final_objects": scene.objects,
                   "roles": scene.roles, "variant": "default"}
    ds = EpisodeDataset.create(root, ep.fps, {c: f.shape[1:3] for c, f in ep.frames.items()})
    ds.append(ep)
    return f"{root}#0@first"


def test_oracle_lifts_a_demo_from_its_own_fruit(scenes, tmp_path):
    """Pineapple pixels (taller than a strawberry) still land on the strawberry; lifted from a
    strawberry posed where the pineapple stood, the ones above its top fell through to the table."""
    world, a, _ = scenes
    origin = _demo_dataset(tmp_path, a)
    straw = SimWorld(load_config(), variant="strawberry", cameras=["left", "right"])
    try:
        straw.reset(sample_layout(straw, np.random.default_rng(3), TASK))
        obs = straw.observe()
        oracle = make_matcher("oracle", truth=straw.truth)
        ra = render_truth(world.truth, "left", a)
        px = _role_pixels(ra, "fruit", 60)
        cal = straw.calibration("left")
        blank = np.zeros((cal.height, cal.width, 3), np.uint8)
        res = oracle.match(View(blank, "left", cal, origin), px, View.of(obs, "left"))
        seen = res.confidence > 0
        assert seen.mean() > 0.3
        rt = render_truth(straw.truth, "left")
        assert np.mean(_on(rt, "fruit", res.pixels[seen], 3.0)) > 0.9  # on it or at its outline
        # the same through the scene renderer and map_pixels directly
        renderer = SceneRenderer(straw.truth)
        src = renderer.render(a, "left")
        assert src.objects[0].role == "fruit" and (src.labels == ra.labels).all()
        uv, vis, _ = map_pixels(src, rt, px)
        np.testing.assert_array_equal(vis, seen)
        np.testing.assert_allclose(uv[seen], res.pixels[seen], atol=1e-9)
        renderer.close()
    finally:
        straw.close()
