"""The ``dense`` matcher: bundled weights, the network's shapes, the shared search, the cache, and
the shipped weights on two rendered views of the default scene, scored against the simulator's truth."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from tether.correspondence.base import View  # noqa: E402
from tether.correspondence.dense import DenseMatcher, bundled_weights  # noqa: E402
from tether.correspondence.dense_net import DenseDescriptorNet  # noqa: E402
from tether.correspondence.feature_cache import FeatureCache  # noqa: E402
from tether.correspondence.registry import make_matcher  # noqa: E402
from tether.sim.correspondence_truth import map_pixels, render_truth  # noqa: E402
from tether.sim.layout import sample_layout  # noqa: E402
from tether.sim.world import SimWorld  # noqa: E402


def _scene(shift: tuple[int, int] = (0, 0)) -> np.ndarray:
    """A smooth background with one distinct blob object, optionally moved."""
    rng = np.random.default_rng(4)
    img = np.full((240, 320, 3), 120, np.uint8)
    img[:, :, 0] = np.linspace(90, 150, 320).astype(np.uint8)[None, :]
    obj = (rng.random((40, 40, 3)) * 80 + np.array([160, 40, 20])).clip(0, 255).astype(np.uint8)
    y, x = 100 + shift[1], 140 + shift[0]
    img[y : y + 40, x : x + 40] = obj
    return img


def test_network_shapes_and_unit_descriptors():
    net = DenseDescriptorNet(dim=8).eval()
    with torch.inference_mode():
        y = net(torch.rand(2, 3, 64, 96) * 255)
    assert y.shape == (2, 8, 32, 48)
    np.testing.assert_allclose(y.norm(dim=1).numpy(), 1.0, atol=1e-5)


def test_bundled_weights_load_from_package_data_and_are_small():
    path = bundled_weights()
    assert path.stat().st_size < 20e6
    m = make_matcher("dense")
    assert isinstance(m, DenseMatcher) and m.parallel_views
    assert m.meta["held_out"] == ["apple", "strawberry", "basket", "cup"]


def test_map_covers_the_image_on_a_four_pixel_grid():
    m = make_matcher("dense")
    img = _scene()
    dm = m.descriptor_map(img)
    assert dm.image_hw == (240, 320)
    assert dm.fmap.shape[1:] == (64, 80) and dm.cell_px == pytest.approx(4.0)  # half, padded to 16
    assert dm.extent_hw == (256.0, 320.0)


def test_unchanged_points_stay_and_moved_object_is_found():
    m = make_matcher("dense")
    src, tgt = View(_scene(), "left"), View(_scene((12, 6)), "left")
    static = np.array([[20.0, 20.0], [300.0, 220.0]])
    r = m.match(src, static, tgt)
    np.testing.assert_array_equal(r.pixels, static)
    q = np.array([[160.0, 120.0]])  # the blob's middle
    r = m.match(src, q, tgt)
    assert np.linalg.norm(r.pixels[0] - (q[0] + [12, 6])) < 6.0


def test_feature_cache_round_trip(tmp_path):
    m = make_matcher("dense")
    m.attach_cache(FeatureCache(tmp_path))
    src = View(_scene(), "left", persistent=True)
    tgt = View(_scene((12, 6)), "left")
    first = m.match(src, np.array([[160.0, 120.0]]), tgt)
    assert list(tmp_path.rglob("*.npz"))
    fresh = make_matcher("dense")
    fresh.attach_cache(FeatureCache(tmp_path))
    again = fresh.match(src, np.array([[160.0, 120.0]]), tgt)
    np.testing.assert_allclose(first.pixels, again.pixels, atol=1e-6)


def test_bad_weights_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "w.pt"
    torch.save({"nope": 1}, bad)
    with pytest.raises(ValueError, match="not a dense-matcher weights file"):
        DenseMatcher(weights=bad)


@pytest.fixture(scope="module")
def rendered_pair():
    """Two layouts of pineapple-table-bowl seen by the left camera (640x480, with its noise), and
    the truth of each (depth and object labels)."""
    world = SimWorld(cameras=["left"])
    out = []
    try:
        for seed in (1, 2):
            world.reset(sample_layout(world, np.random.default_rng(seed), "pineapple-table-bowl"))
            view = View(world.render(["left"])["left"], "left", calibration=world.calibration("left"))
            out.append((view, render_truth(world.truth, "left")))
    finally:
        world.close()
    return out


@pytest.mark.parametrize("role", ["fruit", "container"])
def test_shipped_weights_follow_a_moved_object_in_rendered_views(rendered_pair, role):
    (src, ra), (tgt, rb) = rendered_pair
    label = next(i for i, f in enumerate(ra.objects) if f.role == role)
    ys, xs = np.nonzero(ra.labels == label)
    pick = np.random.default_rng(0).choice(len(xs), 30, replace=False)
    px = np.c_[xs[pick], ys[pick]].astype(float)
    truth_uv, visible, _ = map_pixels(ra, rb, px)
    assert visible.sum() >= 25
    r = make_matcher("dense").match(src, px, tgt)
    assert r.pixels.shape == (30, 2) and np.isfinite(r.pixels).all()
    err = np.linalg.norm(r.pixels - truth_uv, axis=1)[visible]
    assert np.median(err) < 4.0, f"median error {np.median(err):.1f} px"
    target = next(i for i, f in enumerate(rb.objects) if f.role == role)
    ij = np.round(r.pixels).astype(int).clip(0, [rb.labels.shape[1] - 1, rb.labels.shape[0] - 1])
    assert (rb.labels[ij[:, 1], ij[:, 0]] == target).mean() >= 0.7
