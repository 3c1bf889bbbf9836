"""Procedural fruits and containers: varied, seeded, never the held-out variants, default untouched."""

from __future__ import annotations

import numpy as np

from tether.sim.config import load_config
from tether.sim.procedural import (
    _close_to,
    held_out_objects,
    procedural_config,
    procedural_mjcf,
    procedural_world,
    sample_container,
    sample_fruit,
)
from tether.sim.scene import build_mjcf


def test_samples_never_come_close_to_the_held_out_variants():
    held = held_out_objects()
    assert {o.name for o in held} == {"apple", "strawberry", "basket", "cup"}
    rng = np.random.default_rng(0)
    for i in range(200):
        for s in (sample_fruit(rng, f"f{i}", held), sample_container(rng, f"c{i}", held)):
            assert not any(_close_to(s.config, o) for o in held)
    # the guard itself fires on the variants
    assert all(_close_to(o, o) for o in held)


def test_samples_vary_and_are_seeded():
    held = held_out_objects()
    a = [sample_fruit(np.random.default_rng(k), "f", held) for k in range(10)]
    b = [sample_fruit(np.random.default_rng(k), "f", held) for k in range(10)]
    assert [x.config for x in a] == [x.config for x in b]
    assert len({round(x.config.radius, 4) for x in a}) == 10
    assert len({x.profile for x in a}) == 10


def test_procedural_mjcf_swaps_only_the_procedural_meshes():
    held = held_out_objects()
    rng = np.random.default_rng(3)
    f, c = sample_fruit(rng, "pf", held), sample_container(rng, "pc", held)
    cfg = procedural_config(f, c)
    assert set(cfg.objects) >= {"pf", "pc"}
    assert not set(cfg.objects) & {"apple", "strawberry", "basket", "cup"}
    assert procedural_mjcf(cfg, [f, c]) != build_mjcf(cfg)


def test_procedural_world_renders_and_default_scene_is_unchanged():
    w = procedural_world(5)
    try:
        img = w.render(["left"])["left"]
        assert img.shape == (480, 640, 3)
        assert w.fruit == "pfruit5" and w.container == "pcont5"
    finally:
        w.close()
    from tether.sim.world import SimWorld

    d = SimWorld(load_config(), render=False)
    assert d.fruit == "pineapple" and d.container == "bowl"
    assert d.model.nmesh == build_mjcf(load_config()).count("<mesh ")
    d.close()


def test_containers_span_bowls_and_cups_and_some_things_are_grey():
    held = held_out_objects()
    rng = np.random.default_rng(1)
    cs = [sample_container(rng, f"c{i}", held).config for i in range(120)]
    tall = [c for c in cs if c.height > 1.2 * c.radius]  # cup-like: taller than wide-ish
    wide = [c for c in cs if c.radius > c.height]
    assert len(tall) > 20 and len(wide) > 40
    grey = [c for c in cs if max(c.color) - min(c.color) < 0.15 * max(c.color)]
    assert 5 < len(grey) < 60


def test_procedural_worlds_have_the_default_camera_noise():
    w = procedural_world(2)
    try:
        base = load_config()
        assert w.config.cameras["left"].read_noise == base.cameras["left"].read_noise > 0
        assert w.config.lighting == base.lighting
        a, b = w.render(["left"])["left"], w.render(["left"])["left"]
        assert np.abs(a.astype(int) - b).max() > 0  # two frames of one scene are never identical
    finally:
        w.close()
