"""Pictures and pixel differences of MuJoCo's default tessellation (28 x 16) against the scene's
(16 x 10), one world per setting with the same layout and camera-noise seed, at 640x480.

    MUJOCO_GL=egl python benchmarks/results/sim_speed_s11/tessellation_pictures.py
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from tether.sim.challenge.config import scene_for
from tether.sim.world import SimWorld

HERE = Path(__file__).parent
rows, tiles = [], []
for task in ("pineapple-table-bowl", "wipe-board", "hang-tape", "open-cabinet", "insert-pod"):
    imgs = {}
    for name, tess in (("28x16", (28, 16)), ("16x10", None)):
        w = SimWorld(scene_for(task), cameras=["left"])
        if tess is not None:
            w.model.vis.quality.numslices, w.model.vis.quality.numstacks = tess
        w.truth.reset_scene(np.random.default_rng(0), task)
        w.seed_noise(0)
        imgs[name] = w.render()["left"]
        w.close()
    a, b = imgs["28x16"].astype(int), imgs["16x10"].astype(int)
    d = np.abs(a - b).max(axis=2)
    rows.append({"task": task, "mean_abs_diff": float(np.abs(a - b).mean()), "max_abs_diff": int(d.max()),
                 "pixels_differing_over_8": int((d > 8).sum()), "pixels": int(d.size)})
    print(rows[-1], flush=True)
    heat = cv2.applyColorMap(np.clip(d * 8, 0, 255).astype(np.uint8), cv2.COLORMAP_INFERNO)[..., ::-1]
    tiles.append(np.concatenate([imgs["28x16"], imgs["16x10"], heat], axis=1))
sheet = np.concatenate(tiles, axis=0)
cv2.imwrite(str(HERE / "tessellation.png"), cv2.resize(sheet, None, fx=0.5, fy=0.5)[..., ::-1])
(HERE / "tessellation.json").write_text(json.dumps(rows, indent=1))
