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
from tether.evaluation import trial_rng
from tether.sim.config import load_config
from tether.sim.correspondence_truth import map_pixels, render_truth, scene_state
from tether.sim.layout import sample_layout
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
    demo_world = SimWorld(cfg, cameras=["left"])
    world = SimWorld(cfg, variant=args.variant, cameras=["left"])
    matcher = make_matcher(args.backend)
    world.reset(sample_layout(world, trial_rng(0, args.trial), TASK))
    image = world.render(["left"])["left"]
    target = render_truth(world, "left", scene_state(world))
    for d in summaries:
        source = render_truth(demo_world, "left", d.sim_state)
        kp = d.keypoints["left"]
        uv, vis, _ = map_pixels(source, target, kp)
        got = matcher.match(View(d.images["left"], "left", d.calibration["left"]), kp,
                            View(image, "left", world.calibration("left")))
        ij = np.clip(np.round(got.pixels).astype(int), 0, [image.shape[1] - 1, image.shape[0] - 1])
        print(json.dumps({"demo": d.episode, "truth": uv.round(1).tolist(), "visible": vis.tolist(),
                          "matched": got.pixels.round(1).tolist(),
                          "error_px": np.linalg.norm(got.pixels - uv, axis=1).round(1).tolist(),
                          "confidence": got.confidence.round(2).tolist(),
                          "landed_on": target.labels[ij[:, 1], ij[:, 0]].tolist()}))


if __name__ == "__main__":
    main()
