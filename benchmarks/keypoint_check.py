"""Where a matcher puts the pineapple-table-bowl demos' keypoints in one variant scene, vs the truth.

    python benchmarks/keypoint_check.py --demos runs/demos --variant basket [--backend dense] [--demos-used 4]

A quick look (one scene, the left view) for the variant rows of the policy table: per demo, the
grasp and release keypoints' true target pixels (``tether.sim.correspondence_truth``), the
matched ones, their confidence, and which object the match landed on (0 fruit, 1 container,
-1 static). Privileged: a diagnosis tool.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tether.correspondence.base import View
from tether.correspondence.registry import make_matcher
from tether.sim.config import load_config
from tether.sim.correspondence_truth import SceneRenderer, map_pixels
from tether.sim.evaluation import trial_rng
from tether.sim.world import SimWorld
from tether.summary import load_summaries

TASK = "pineapple-table-bowl"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", type=Path, required=True)
    ap.add_argument("--variant", default=None)
    ap.add_argument("--backend", default="dense")
    ap.add_argument("--demos-used", type=int, default=4)
    ap.add_argument("--trial", type=int, default=0)
    args = ap.parse_args()
    cfg = load_config()
    summaries = load_summaries(args.demos, TASK, limit=args.demos_used)
    world = SimWorld(cfg, variant=args.variant, cameras=["left"])
    renderer = SceneRenderer(world.truth)
    matcher = make_matcher(args.backend, truth=world.truth)
    world.truth.reset_scene(trial_rng(0, args.trial), TASK)
    obs = world.observe()
    image = obs.images["left"]
    target = renderer.render(world.truth.scene_at(obs.frame_id), "left")
    for d in summaries:
        source = renderer.render(world.truth.scene_at(d.origin("first")), "left")
        kp = d.keypoints["left"]
        uv, vis, _ = map_pixels(source, target, kp)
        got = matcher.match(View(d.images["left"], "left", d.calibration["left"], d.origin("first")), kp,
                            View.of(obs, "left"))
        ij = np.clip(np.round(got.pixels).astype(int), 0, [image.shape[1] - 1, image.shape[0] - 1])
        print(json.dumps({"demo": d.episode, "truth": uv.round(1).tolist(), "visible": vis.tolist(),
                          "matched": got.pixels.round(1).tolist(),
                          "error_px": np.linalg.norm(got.pixels - uv, axis=1).round(1).tolist(),
                          "confidence": got.confidence.round(2).tolist(),
                          "landed_on": target.labels[ij[:, 1], ij[:, 0]].tolist()}))


if __name__ == "__main__":
    main()
