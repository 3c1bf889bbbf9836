"""Decision latency of the Tether policy with 10 demos: cold (first scene) and warm.

    python benchmarks/policy_latency.py --demos runs/bench/demos [--backend sift] [--scenes 10]

Run it on an otherwise idle machine (the load average at start and end is recorded). Prints a
table (the cold first decision, the median of the warm ones, the mean of all including the first)
and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from tether.correspondence.registry import make_matcher
from tether.policies import PolicyConfig, TetherPolicy
from tether.sim.evaluation import trial_rng
from tether.sim.world import SimWorld
from tether.summary import load_summaries


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", type=Path, default=Path("runs/bench/demos"))
    ap.add_argument("--backend", default="sift")
    ap.add_argument("--task", default="pineapple-table-bowl")
    ap.add_argument("--scenes", type=int, default=10)
    ap.add_argument("--out", type=Path, default=Path("runs/bench"))
    args = ap.parse_args()
    load_start = os.getloadavg()
    t0 = time.perf_counter()
    demos = load_summaries(args.demos, args.task, limit=10)
    load_s = time.perf_counter() - t0
    world = SimWorld(cameras=["left", "right"])
    policy = TetherPolicy(demos, make_matcher(args.backend, truth=world.truth), PolicyConfig())
    rows = []
    for i in range(args.scenes):
        world.truth.reset_scene(trial_rng(123, i), args.task)
        obs = world.observe()
        t = time.perf_counter()
        plan = policy.plan(obs)
        rows.append({"total": time.perf_counter() - t, **plan.timings})
    world.close()
    warm = rows[1:] or rows
    med = {k: float(np.median([r[k] for r in warm])) for k in rows[0]}
    mean_all = float(np.mean([r["total"] for r in rows]))
    load_end = os.getloadavg()
    print(f"\n## Decision latency, {args.backend}, {len(demos)} demos, {args.task}\n")
    print("| | total s | matching s | triangulation ms | warping ms |\n|---|---|---|---|---|")
    print(f"| first scene (cold caches) | {rows[0]['total']:.3f} | {rows[0]['matching']:.3f} | "
          f"{rows[0]['triangulation'] * 1e3:.2f} | {rows[0]['warping'] * 1e3:.2f} |")
    print(f"| median of the next {len(warm)} | {med['total']:.3f} | {med['matching']:.3f} | "
          f"{med['triangulation'] * 1e3:.2f} | {med['warping'] * 1e3:.2f} |")
    print(f"| mean of all {len(rows)} (first included) | {mean_all:.3f} | | | |")
    print(f"\nloading {len(demos)} summaries: {load_s:.2f} s; load average at start "
          f"{[round(x, 2) for x in load_start]}, at end {[round(x, 2) for x in load_end]}")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"policy_latency_{args.backend}.json"
    path.write_text(json.dumps({"backend": args.backend, "task": args.task, "num_demos": len(demos),
                                "summaries_load_s": load_s, "per_scene": rows, "warm_median": med,
                                "mean_all_s": mean_all, "load_average_start": list(load_start),
                                "load_average_end": list(load_end)}, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
