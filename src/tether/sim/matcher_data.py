"""Render pairs for training a matcher: procedural worlds, each seen in a few random layouts.

One file per world (``world_00042.npz``) holds, for every layout and static camera, the RGB image,
the depth, per-pixel object labels and the object frames that :mod:`tether.sim.correspondence_truth`
maps pixels with. Files are written atomically and existing ones are skipped, so a killed run
picks up where it stopped. :class:`RenderSet` loads them and draws training pairs: the same
object moved and turned (two layouts of one world) or two instances of a category (two worlds,
fruit to fruit and container to container, mapped by relative position on the object).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tether.geometry import CameraCalibration
from tether.sim.correspondence_truth import ObjectFrame, TruthRender, map_pixels, render_truth
from tether.sim.layout import sample_layout
from tether.sim.procedural import procedural_world
from tether.sim.tasks import TASK_NAMES

ROLES = ("fruit", "container")


@dataclass(frozen=True)
class RenderConfig:
    worlds: int = 120
    layouts: int = 4  # layouts per world
    seed: int = 0
    default_object_fraction: float = 0.15  # worlds that keep the scene's own pineapple (or bowl)


def render_world(index: int, cfg: RenderConfig) -> dict[str, NDArray]:
    """Arrays of one world: rgb (L, C, H, W, 3), depth, labels, frames (L, 2, 17), calibrations."""
    rng = np.random.default_rng([cfg.seed, index, 77])
    u = rng.random()
    frac = cfg.default_object_fraction
    world = procedural_world(cfg.seed * 100_003 + index, default_fruit=u < frac,
                             default_container=frac <= u < 2 * frac)
    try:
        cams = world.config.static_cameras
        rgb, depth, labels, frames = [], [], [], []
        for _ in range(cfg.layouts):
            for _attempt in range(20):
                task = None if rng.random() < 0.4 else str(rng.choice(TASK_NAMES))
                try:
                    world.reset(sample_layout(world, rng, task))
                    break
                except Exception:  # a layout the sampler cannot fit (a big container): draw again
                    continue
            world.relight()  # the room's light drifts between episodes, as in the default scene
            imgs = world.render(cams)  # with the cameras' read noise and gain flicker
            truths = [render_truth(world.truth, c) for c in cams]
            rgb.append([imgs[c] for c in cams])
            depth.append([t.depth.astype(np.float16) for t in truths])
            labels.append([t.labels for t in truths])
            fr = []
            for role in ROLES:
                f = next(o for o in truths[0].objects if o.role == role)
                fr.append(np.r_[f.position, f.rotation.ravel(), f.size, f.symmetry, ROLES.index(role)])
            frames.append(fr)
        cals = [world.calibration(c) for c in cams]
        return {"rgb": np.asarray(rgb, np.uint8), "depth": np.asarray(depth, np.float16),
                "labels": np.asarray(labels, np.int8), "frames": np.asarray(frames, np.float64),
                "K": np.asarray([c.K for c in cals]), "T": np.asarray([c.world_from_camera for c in cals]),
                "cameras": np.asarray(cams)}
    finally:
        world.close()


def render_all(out: Path, cfg: RenderConfig, progress: Callable[[int], None] | None = None) -> list[Path]:
    """Render every world not yet on disk; returns all world files in order."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(cfg.worlds):
        path = out / f"world_{cfg.seed:02d}_{i:05d}.npz"
        if not path.exists():
            arrays = render_world(i, cfg)
            fd, tmp = tempfile.mkstemp(dir=out, suffix=".tmp")
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **arrays)
            os.replace(tmp, path)
        paths.append(path)
        if progress is not None:
            progress(i)
    return paths


def _frame(row: NDArray) -> ObjectFrame:
    return ObjectFrame(ROLES[int(row[16])], row[:3], row[3:12].reshape(3, 3), row[12:15], int(row[15]))


class RenderSet:
    """The rendered worlds in memory, and training pairs drawn from them with their truth."""

    def __init__(self, paths: list[Path]) -> None:
        if not paths:
            raise ValueError("no rendered worlds to train on")
        self.worlds = []
        for p in paths:
            with np.load(p, allow_pickle=False) as z:
                self.worlds.append({k: z[k] for k in z.files})
        self.cameras = [str(c) for c in self.worlds[0]["cameras"]]

    def truth(self, w: int, layout: int, cam: int) -> TruthRender:
        d = self.worlds[w]
        h, wd = d["depth"].shape[-2:]
        cal = CameraCalibration(self.cameras[cam], d["K"][cam], d["T"][cam], wd, h)
        frames = tuple(_frame(r) for r in d["frames"][layout])
        return TruthRender(self.cameras[cam], cal, d["depth"][layout, cam].astype(np.float32),
                           d["labels"][layout, cam], frames)

    def image(self, w: int, layout: int, cam: int) -> NDArray[np.uint8]:
        return self.worlds[w]["rgb"][layout, cam]

    def sample_pair(self, rng: np.random.Generator, cross_fraction: float = 0.5
                    ) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
        """(world, layout, camera) of a source and a target seen by the same camera."""
        n = len(self.worlds)
        cam = int(rng.integers(len(self.cameras)))
        ws = int(rng.integers(n))
        nl = self.worlds[ws]["rgb"].shape[0]
        if rng.random() < cross_fraction and n > 1:
            wt = int((ws + rng.integers(1, n)) % n)
            lt = int(rng.integers(self.worlds[wt]["rgb"].shape[0]))
            return (ws, int(rng.integers(nl)), cam), (wt, lt, cam)
        la, lb = rng.choice(nl, 2, replace=nl < 2)
        return (ws, int(la), cam), (ws, int(lb), cam)

    def correspondences(self, src: tuple[int, int, int], tgt: tuple[int, int, int], pixels: NDArray
                        ) -> tuple[NDArray, NDArray[np.bool_], NDArray[np.int8]]:
        return map_pixels(self.truth(*src), self.truth(*tgt), pixels)
