"""Decision latency of the Tether policy with 10 demos: cold (first scene) and warm.

    python benchmarks/policy_latency.py --demos runs/bench/demos [--backend sift] [--scenes 10]
        [--feature-cache DIR] [--tag NAME]

Run it on an otherwise idle machine (the load average at start and end is recorded, and the
process CPU time of every decision beside its wall time, which a busy machine inflates less).
``--feature-cache`` attaches an on-disk feature cache as ``tether eval`` does (an empty folder:
demos never seen before; run again: demos whose features earlier runs stored). Prints a table
(the cold first decision, the median of the warm ones, the mean of all including the first)
and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np

from tether.correspondence.feature_cache import FeatureCache
from tether.correspondence.registry import make_matcher
from tether.policies import PolicyConfig, TetherPolicy
from tether.sim.evaluation import trial_rng
from tether.sim.world import SimWorld
from tether.summary import load_summaries


def _code_version() -> str:
    """The git commit of the tether package that ran (it may differ from this script's)."""
    import tether

    try:
        cmd = ["git", "-C", str(Path(tether.__file__).parent), "rev-parse", "--short", "HEAD"]
        return subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", type=Path, default=Path("runs/bench/demos"))
    ap.add_argument("--backend", default="sift")
    ap.add_argument("--task", default="pineapple-table-bowl")
    ap.add_argument("--scenes", type=int, default=10)
    ap.add_argument("--feature-cache", type=Path, default=None,
                    help="attach an on-disk feature cache in this folder (as tether eval does)")
    ap.add_argument("--tag", default="", help="suffix of the JSON file name")
    ap.add_argument("--out", type=Path, default=Path("runs/bench"))
    args = ap.parse_args()
    load_start = os.getloadavg()
    t0 = time.perf_counter()
    demos = load_summaries(args.demos, args.task, limit=10)
    load_s = time.perf_counter() - t0
    world = SimWorld(cameras=["left", "right"])
    cache = FeatureCache(args.feature_cache) if args.feature_cache is not None else None
    cached_before = len(list(args.feature_cache.rglob("*.npz"))) if args.feature_cache is not None else 0
    policy = TetherPolicy(demos, make_matcher(args.backend, truth=world.truth), PolicyConfig(),
                          feature_cache=cache)
    rows = []
    for i in range(args.scenes):
        world.truth.reset_scene(trial_rng(123, i), args.task)
        obs = world.observe()
        t, c = time.perf_counter(), time.process_time()
        plan = policy.plan(obs)
        rows.append({"total": time.perf_counter() - t, "cpu_s": time.process_time() - c,
                     "source": int(plan.source), **plan.timings})
    world.close()
    warm = rows[1:] or rows
    keys = [k for k in rows[0] if k != "source"]
    med = {k: float(np.median([r[k] for r in warm])) for k in keys}
    mean_all = float(np.mean([r["total"] for r in rows]))
    load_end = os.getloadavg()
    print(f"\n## Decision latency, {args.backend}, {len(demos)} demos, {args.task}\n")
    print("| | total s | CPU s | matching s | triangulation ms | warping ms |\n|---|---|---|---|---|---|")
    first = rows[0]
    print(f"| first scene (cold caches) | {first['total']:.3f} | {first['cpu_s']:.3f} | "
          f"{first['matching']:.3f} | {first['triangulation'] * 1e3:.2f} | {first['warping'] * 1e3:.2f} |")
    print(f"| median of the next {len(warm)} | {med['total']:.3f} | {med['cpu_s']:.3f} | "
          f"{med['matching']:.3f} | {med['triangulation'] * 1e3:.2f} | {med['warping'] * 1e3:.2f} |")
    print(f"| mean of all {len(rows)} (first included) | {mean_all:.3f} | "
          f"{np.mean([r['cpu_s'] for r in rows]):.3f} | | | |")
    print(f"\nloading {len(demos)} summaries: {load_s:.2f} s; load average at start "
          f"{[round(x, 2) for x in load_start]}, at end {[round(x, 2) for x in load_end]}")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"policy_latency_{args.backend}{'_' + args.tag if args.tag else ''}.json"
    path.write_text(json.dumps({
        "backend": args.backend, "task": args.task, "num_demos": len(demos), "code": _code_version(),
        "feature_cache": str(args.feature_cache) if args.feature_cache is not None else None,
        "cached_entries_before": cached_before, "summaries_load_s": load_s, "per_scene": rows,
        "warm_median": med, "mean_all_s": mean_all,
        "mean_all_cpu_s": float(np.mean([r["cpu_s"] for r in rows])),
        "load_average_start": list(load_start), "load_average_end": list(load_end),
        "cpu_count": os.cpu_count(), "machine": platform.processor() or platform.machine(),
        "opencv": cv2.__version__, "numpy": np.__version__}, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
