"""Render pairs for matcher training: written once, resumable, with visible correspondences."""

from __future__ import annotations

import numpy as np

from tether.sim.matcher_data import RenderConfig, RenderSet, render_all


def test_render_all_writes_resumable_worlds_with_truth(tmp_path):
    cfg = RenderConfig(worlds=2, layouts=2, seed=3)
    paths = render_all(tmp_path, cfg)
    assert [p.name for p in paths] == ["world_03_00000.npz", "world_03_00001.npz"]
    stamp = [p.stat().st_mtime_ns for p in paths]
    assert [p.stat().st_mtime_ns for p in render_all(tmp_path, cfg)] == stamp  # skipped, not redone
    data = RenderSet(paths)
    rng = np.random.default_rng(0)
    for cross in (0.0, 1.0):
        src, tgt = data.sample_pair(rng, cross)
        assert (src[0] != tgt[0]) == (cross == 1.0) and src[2] == tgt[2]
        truth = data.truth(*src)
        ys, xs = np.nonzero(truth.labels >= 0)
        px = np.c_[xs, ys][::20].astype(float)
        uv, vis, lab = data.correspondences(src, tgt, px)
        assert uv.shape == px.shape and vis.any()
        assert set(np.unique(lab)) <= {0, 1}
