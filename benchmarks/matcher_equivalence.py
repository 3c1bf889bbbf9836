"""Does a matcher change give the same answers? Its outputs on real decisions, saved and compared.

    PYTHONPATH=<old checkout>/src python benchmarks/matcher_equivalence.py run --out old.npz
    PYTHONPATH=<new checkout>/src python benchmarks/matcher_equivalence.py run --out new.npz
    python benchmarks/matcher_equivalence.py compare old.npz new.npz [--json diff.json]

``run`` lays out the scenes ``tether eval`` would (seed, trials, the cameras' noise), matches
every demo's keypoints into both views single-threaded, in the policy's order, and stores the
pixels and confidences; ``compare`` prints how many match calls are bit-identical and the largest
pixel and confidence differences.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tether.correspondence.base import View
from tether.correspondence.registry import make_matcher
from tether.sim.evaluation import _demos_and_world, trial_noise_seed, trial_rng

CAMERAS = ("left", "right")


def run(args: argparse.Namespace) -> None:
    arrays: dict[str, np.ndarray] = {}
    for task in args.tasks.split(","):
        demos, world = _demos_and_world(task, args.demos, 10, None, None)
        matcher = make_matcher(args.backend, truth=world.truth)
        for trial in range(args.trials):
            world.truth.reset_scene(trial_rng(args.seed, trial), task)
            world.seed_noise(trial_noise_seed(args.seed, trial))
            obs = world.observe()
            for cam in CAMERAS:
                scene = View.of(obs, cam)
                for d in demos:
                    src = View(d.images[cam], cam, d.calibration[cam], persistent=True)
                    r = matcher.match(src, d.keypoints[cam], scene)
                    key = f"{task}/{trial}/{cam}/{d.episode}"
                    arrays[key + "/pixels"], arrays[key + "/confidence"] = r.pixels, r.confidence
        world.close()
    np.savez(args.out, **arrays)
    print(f"wrote {args.out}: {len(arrays) // 2} match calls")


def compare(args: argparse.Namespace) -> None:
    with np.load(args.a) as za, np.load(args.b) as zb:
        if set(za.files) != set(zb.files):
            raise SystemExit("the two runs matched different decisions")
        keys = sorted({k.rsplit("/", 1)[0] for k in za.files})
        dp = np.array([np.abs(za[k + "/pixels"] - zb[k + "/pixels"]).max() for k in keys])
        dc = np.array([np.abs(za[k + "/confidence"] - zb[k + "/confidence"]).max() for k in keys])
    out = {"match_calls": len(keys), "identical_pixels": float(np.mean(dp == 0)),
           "identical_confidence": float(np.mean(dc == 0)), "max_pixel_diff": float(dp.max()),
           "mean_pixel_diff": float(dp.mean()), "max_confidence_diff": float(dc.max()),
           "calls_over_0.01px": int((dp > 0.01).sum())}
    print("| match calls | bit-identical pixels | bit-identical conf | max px diff | mean px diff | "
          "max conf diff |\n|---|---|---|---|---|---|")
    print(f"| {out['match_calls']} | {out['identical_pixels']:.3f} | {out['identical_confidence']:.3f} | "
          f"{out['max_pixel_diff']:.3g} | {out['mean_pixel_diff']:.3g} | {out['max_confidence_diff']:.3g} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"a": str(args.a), "b": str(args.b), **out}, indent=2))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--demos", type=Path, default=Path("runs/bench/demos"))
    r.add_argument("--tasks", default="pineapple-table-bowl,bowl-table-shelf")
    r.add_argument("--trials", type=int, default=10)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--backend", default="sift")
    r.add_argument("--out", type=Path, required=True)
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    c.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    run(args) if args.cmd == "run" else compare(args)


if __name__ == "__main__":
    main()
