"""Procedurally generated fruits and containers, for training a matcher in the simulated world.

Each object is an :class:`~tether.sim.config.ObjectConfig` of a built-in kind (``round_fruit``
or ``bowl``, which give it collision geometry and physics) whose *visual* mesh is replaced by a
random lathe profile: egg, pear, squat or tall fruits, optionally with a stem or a leafy crown;
containers with straight, flared or rounded walls, wide and low (bowls) or narrow and tall (cups),
sometimes faceted. Size, colour (one in five nearly grey) and texture (blotchy noise, checks,
flat) are random too. The scene's evaluation variants (apple, strawberry,
basket, cup) are held out: they are never built here, and a sample that comes close to one of
them (size and colour) is drawn again, so a matcher trained on these worlds has never seen them.

The default scene's behaviour does not change: procedural worlds are separate ``SimWorld``s built
from their own MJCF (``SimWorld(config, mjcf=...)``).
"""

from __future__ import annotations

import colorsys
import re
from dataclasses import dataclass, replace

import numpy as np

from tether.sim.config import ObjectConfig, SceneConfig, load_config
from tether.sim.scene import BOTTOM_THICKNESS, WALL_THICKNESS, build_mjcf, lathe_mesh
from tether.sim.world import SimWorld

HELD_OUT = ("apple", "strawberry", "basket", "cup")  # the evaluation variants: never trained on
TEXTURE_CHOICES = ("noise", "noise", "noise", "checker", "flat")


@dataclass(frozen=True)
class ProceduralShape:
    """A procedural object: its config (kind, sizes, colour) and its visual lathe profile."""

    config: ObjectConfig
    profile: tuple[tuple[float, float], ...]  # (radius, z) from the base up
    segments: int = 40  # lathe segments: few make a faceted object
    crown: int = 0  # leaves on top (0 none)
    stem: bool = False


def _color(rng: np.random.Generator) -> tuple[float, float, float]:
    """Any hue; one in five nearly grey (white, grey, black things exist too)."""
    grey = rng.random() < 0.2
    h, s = rng.uniform(0, 1), rng.uniform(0.0, 0.15) if grey else rng.uniform(0.25, 1.0)
    v = rng.uniform(0.3, 1.0)
    return tuple(float(c) for c in colorsys.hsv_to_rgb(h, s, v))  # type: ignore[return-value]


def _fruit_profile(rng: np.random.Generator, r: float, h: float) -> list[tuple[float, float]]:
    p = rng.uniform(0.6, 1.6)  # roundness of the outline: < 1 pointy, > 1 boxy
    taper = rng.uniform(-0.45, 0.45)  # pear (> 0: wider at the base) or top-heavy
    flat = rng.uniform(0.25, 0.6)  # radius of the flat patch it stands on, as a fraction of r
    ts = np.linspace(-np.pi / 2, np.pi / 2, 16)
    out = [(0.0, 0.0)]
    for t in ts:
        z = 0.5 + 0.5 * np.sin(t)
        rad = r * np.abs(np.cos(t)) ** (1.0 / p) * (1.0 + taper * (0.5 - z) * 2.0) / (1.0 + abs(taper))
        out.append((float(max(rad, flat * r if z < 0.05 else 0.0)), float(z * h)))
    out[-1] = (0.0, h)
    return out


def _container_profile(rng: np.random.Generator, r: float, rb: float, h: float) -> list[tuple[float, float]]:
    gamma = rng.uniform(0.45, 2.2)  # wall curvature: < 1 rounded belly, > 1 flared
    zs = np.linspace(0.0, 1.0, 8)
    outer = [(rb + (r - rb) * z**gamma, z * h) for z in zs]
    inner = [(max(rr - WALL_THICKNESS, 0.0), max(z, BOTTOM_THICKNESS)) for rr, z in outer[::-1]]
    return [(0.0, 0.0), *outer, *inner, (0.0, BOTTOM_THICKNESS)]


def _close_to(a: ObjectConfig, b: ObjectConfig, tol: float = 0.2) -> bool:
    """Same family, sizes within ``tol`` and a similar colour: too close to a held-out object."""
    if (a.kind in ("bowl", "basket", "cup")) != (b.kind in ("bowl", "basket", "cup")):
        return False
    sizes = [(a.radius, b.radius), (a.height, b.height), (a.bottom_radius, b.bottom_radius)]
    near = all(abs(x / y - 1.0) < tol for x, y in sizes)
    return near and float(np.linalg.norm(np.subtract(a.color, b.color))) < 0.35


def held_out_objects(base: SceneConfig | None = None) -> list[ObjectConfig]:
    cfg = base or load_config()
    return [cfg.objects[n] for n in HELD_OUT if n in cfg.objects]


def sample_fruit(rng: np.random.Generator, name: str, held_out: list[ObjectConfig]) -> ProceduralShape:
    while True:
        r = rng.uniform(0.012, 0.040)
        h = float(np.clip(r * rng.uniform(1.0, 3.2), 0.025, 0.11))
        cfg = ObjectConfig(name=name, kind="round_fruit", role="fruit", radius=r, height=h,
                           mass=0.08, color=_color(rng), texture=str(rng.choice(TEXTURE_CHOICES)),
                           bottom_radius=r)
        if not any(_close_to(cfg, o) for o in held_out):
            break
    crown = int(rng.choice([0, 0, 0, 4, 5, 6]))
    return ProceduralShape(cfg, tuple(_fruit_profile(rng, r, h)), int(rng.choice([40, 40, 40, 12, 8])),
                           crown, bool(rng.random() < 0.4) and crown == 0)


CUP_FRACTION = 0.35  # containers drawn narrow and tall (cups, jars) rather than wide and low


def sample_container(rng: np.random.Generator, name: str, held_out: list[ObjectConfig]) -> ProceduralShape:
    """A bowl-like (wide, low, often flared) or, one in three, a cup-like (narrow, tall) container."""
    while True:
        if rng.random() < CUP_FRACTION:
            r = rng.uniform(0.035, 0.06)
            rb = r * rng.uniform(0.7, 1.0)
            h = rng.uniform(0.06, 0.12)
        else:
            r = rng.uniform(0.045, 0.11)
            rb = r * rng.uniform(0.55, 1.0)
            h = rng.uniform(0.03, 0.10)
        cfg = ObjectConfig(name=name, kind="bowl", role="container", radius=r, height=h, mass=0.15,
                           color=_color(rng), texture=str(rng.choice(TEXTURE_CHOICES)), bottom_radius=rb)
        if not any(_close_to(cfg, o) for o in held_out):
            break
    return ProceduralShape(cfg, tuple(_container_profile(rng, r, rb, h)),
                           int(rng.choice([40, 40, 40, 24, 8, 6])))


def _extra_geoms(shape: ProceduralShape, rng: np.random.Generator) -> str:
    r, h = shape.config.radius, shape.config.height
    leaf = tuple(float(c) for c in colorsys.hsv_to_rgb(rng.uniform(0.2, 0.4), 0.8, rng.uniform(0.3, 0.6)))
    rgba = f"{leaf[0]:.3f} {leaf[1]:.3f} {leaf[2]:.3f} 1"
    out = []
    for k in range(shape.crown):
        a = 2 * np.pi * k / shape.crown
        tip = (np.cos(a) * r * 0.5, np.sin(a) * r * 0.5, h + 0.35 * h)
        out.append(f'<geom class="visual" type="capsule" fromto="0 0 {h * 0.95:.5g} {tip[0]:.5g} '
                   f'{tip[1]:.5g} {tip[2]:.5g}" size="{r * 0.12:.4g}" rgba="{rgba}"/>')
    if shape.stem:
        out.append(f'<geom class="visual" type="capsule" fromto="0 0 {h * 0.95:.5g} {r * 0.1:.5g} 0 '
                   f'{h + 0.012:.5g}" size="0.0025" rgba="0.35 0.25 0.12 1"/>')
    return "".join(out)


def procedural_config(fruit: ProceduralShape, container: ProceduralShape,
                      base: SceneConfig | None = None) -> SceneConfig:
    """The base scene (default: the packaged one) with only these two objects and no variants."""
    cfg = base or load_config()
    keep = {n: o for n, o in cfg.objects.items() if o.role == "distractor"}
    objects = {**keep, fruit.config.name: fruit.config, container.config.name: container.config}
    return replace(cfg, objects=objects, fruit=fruit.config.name, container=container.config.name,
                   variants={}, distractors=0, source="<procedural>")


def procedural_mjcf(cfg: SceneConfig, shapes: list[ProceduralShape], seed: int = 0) -> str:
    """``build_mjcf`` of the config with each shape's visual mesh swapped for its own profile."""
    xml = build_mjcf(cfg)
    rng = np.random.default_rng(seed)
    for s in shapes:
        name = s.config.name
        verts, faces, tex = lathe_mesh(list(s.profile), s.segments)
        mesh = f'<mesh name="mesh_{name}" vertex="{verts}" face="{faces}" texcoord="{tex}"/>'
        xml, n = re.subn(rf'<mesh name="mesh_{re.escape(name)}" [^>]*/>', lambda _m, m=mesh: m, xml)
        if n != 1:
            raise RuntimeError(f"procedural object {name!r}: its mesh was not found in the MJCF")
        visual = re.search(rf'<geom name="{re.escape(name)}_visual" [^>]*/>', xml)
        assert visual is not None
        xml = xml[: visual.end()] + _extra_geoms(s, rng) + xml[visual.end():]
    return xml


def procedural_world(seed: int, base: SceneConfig | None = None, *,
                     default_fruit: bool = False, default_container: bool = False) -> SimWorld:
    """A world with a random fruit and container (or the base scene's own, when asked)."""
    rng = np.random.default_rng([seed, 4242])
    cfg0 = base or load_config()
    held = held_out_objects(cfg0)
    fruit = sample_fruit(rng, f"pfruit{seed}", held)
    cont = sample_container(rng, f"pcont{seed}", held)
    cfg = procedural_config(fruit, cont, cfg0)
    shapes = []
    if default_fruit:
        cfg = replace(cfg, objects={**cfg.objects, cfg0.fruit: cfg0.objects[cfg0.fruit]}, fruit=cfg0.fruit)
    else:
        shapes.append(fruit)
    if default_container:
        cfg = replace(cfg, objects={**cfg.objects, cfg0.container: cfg0.objects[cfg0.container]},
                      container=cfg0.container)
    else:
        shapes.append(cont)
    # the base scene's camera noise and light drift apply, seeded per world
    return SimWorld(cfg, mjcf=procedural_mjcf(cfg, shapes, seed), cameras=cfg.static_cameras, noise_seed=seed)
