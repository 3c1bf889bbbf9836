"""The scene estimator's object masks and claims under light drift, with and without the shade gate.

    python benchmarks/vision_masks.py --demos runs/bench/v10/demos --out runs/bench/vision_masks [--scenes 60]

Play relights the room at every rollout (``[lighting]`` in the scene config), so the views it
judges are lit differently from the empty cell the estimator compares them with. This benchmark
draws play-like scenes (task layouts, random play states and stuck ones, as
``benchmarks/vision_state.py``), relights the room before each view, and scores two estimators
learned from the same demos and empty cell: the plain change test, and the change test with the
shade gate (``tether.perception.masks.ShadeGate``: a change of brightness alone is not an object).
Per variant: role pixels found on the background (static scenery; privileged segmentation scores
them), role pixels of the true object found, and the estimate's per-predicate accuracy against
the simulator's truth. Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from tether.perception.estimator import EstimatorConfig, SceneEstimator
from tether.play.stats import claim_matches, wilson
from tether.play.vision import estimate_summary
from tether.sim.correspondence_truth import STATIC, render_truth
from tether.sim.demos import ensure_demos
from tether.sim.perception import cell_setup
from tether.sim.stuck import STUCK
from tether.sim.world import SimWorld
from tether.summary import load_summaries
from tether.tasks import TaskLibrary
from vision_state import scenes

VARIANTS = {"plain change test": False, "with shade gate": True}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path("runs/bench/vision_masks"))
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--stuck", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    lib = TaskLibrary.default()
    for i, task in enumerate(lib.names):
        ensure_demos(task, 10, i * 100, args.demos)
    world = SimWorld()
    setup = cell_setup(world)
    demos = [d for t in lib.names for d in load_summaries(args.demos, t, limit=10)]
    ests = {name: SceneEstimator.learn(setup, demos, lib.specs, EstimatorConfig(shade_gate=gate))
            for name, gate in VARIANTS.items()}
    rng = np.random.default_rng([args.seed, 11])
    world.seed_noise([args.seed, 11])
    rows = {n: {"background_px": [], "object_px_found": [], "object_px": 0, "hits": {}, "counts": {},
                "scenes_with_spurious": 0, "scenes_all_right": 0} for n in VARIANTS}
    t0 = time.perf_counter()
    kinds = []
    for kind in scenes(world, rng, args.scenes, args.stuck, lib.names):
        kinds.append(kind)
        world.relight()  # as every rollout does
        obs = world.observe()
        truth = world.truth.role_state()
        renders = {c: render_truth(world.truth, c) for c in setup.cameras}
        for name, est in ests.items():
            e = est.estimate(obs)
            r = rows[name]
            spurious = 0
            for role, masks in est.last_masks.items():
                for cam, m in masks.items():
                    tr = renders[cam]
                    own = [i for i, f in enumerate(tr.objects) if f.role == role]
                    on_obj = np.isin(tr.labels, own)
                    bg = tr.labels == STATIC
                    spurious += int((m & bg).sum())
                    r["object_px_found"].append(int((m & on_obj).sum()))
                    r["object_px"] += int(on_obj.sum())
            r["background_px"].append(spurious)
            r["scenes_with_spurious"] += spurious > 200
            seen = estimate_summary(e)
            wrong = False
            for role in e.objects:
                for p, ok in claim_matches(seen[role], truth[role]).items():
                    r["counts"][p] = r["counts"].get(p, 0) + 1
                    r["hits"][p] = r["hits"].get(p, 0) + ok
                    wrong |= not ok
            r["scenes_all_right"] += not wrong
    n = len(kinds)
    out = {"scenes": n, "kinds": {k: kinds.count(k) for k in set(kinds)}, "seed": args.seed,
           "stuck_kinds": list(STUCK), "wall_s": time.perf_counter() - t0, "variants": {}}
    print(f"\n{n} scenes, relit before each view\n")
    print("| variant | role px on background (mean, p95) | scenes with > 200 | object px found | "
          "scenes all right | per predicate |")
    print("|---|---|---|---|---|---|")
    for name, r in rows.items():
        bg = np.array(r["background_px"])
        found = sum(r["object_px_found"]) / max(r["object_px"], 1)
        pred = {p: r["hits"][p] / r["counts"][p] for p in r["counts"]}
        lo, hi = wilson(r["scenes_all_right"], n)
        out["variants"][name] = {**r, "object_px_found_share": found, "per_predicate": pred,
                                 "all_right_ci95": [lo, hi]}
        preds = ", ".join(f"{p} {v:.3f}" for p, v in pred.items())
        print(f"| {name} | {bg.mean():.0f}, {np.percentile(bg, 95):.0f} | {r['scenes_with_spurious']} | "
              f"{found:.3f} | {r['scenes_all_right']}/{n} [{lo:.2f}, {hi:.2f}] | {preds} |")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "vision_masks.json"
    path.write_text(json.dumps(out, indent=2, default=float))
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
