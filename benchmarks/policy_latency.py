"""Decision latency of the Tether policy with 10 demos: cold (first scene) and warm.

    python benchmarks/policy_latency.py --demos runs/bench/demos [--backend sift] [--scenes 10]
        [--feature-cache DIR] [--tag NAME]

Run it on an otherwise idle machine (the load average at start and end is recorded, and the
process CPU time of every decision beside its wall time, which a busy machine inflates less).
``--feature-cache`` attaches an on-disk feature cache as ``tether eval`` does (an empty folder:
demos never seen before; run again: demos whose features earlier runs stored). Prints a table
(the cold first decision, the median of the warm ones, the mean of all including the first)
and writes JSON.

    python benchmarks/policy_latency.py --summarize DIR

tabulates the runs in DIR by their ``--tag`` (``<name>_<phase>_r<round>``: e.g. ``new_cold_r1``),
runs of one name and phase pooled over rounds, and writes ``DIR/summary.json``.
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
from tether.correspondence.registry import make_matcher, parse_matcher_spec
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


def summarize(folder: Path) -> None:
    """Pool tagged runs (``<name>_<phase>_r<round>``) over rounds: a table and summary.json."""
    groups: dict[str, list[dict]] = {}
    for path in sorted(folder.glob("policy_latency_*_r*.json")):
        run = json.loads(path.read_text())
        tag = path.stem.split("_", 3)[-1]  # policy_latency_<backend>_<tag>
        groups.setdefault(tag.rsplit("_r", 1)[0], []).append(run)
    rows = {}
    print("| code, feature cache | runs | first decision s (CPU s) | warm median s (CPU s) | "
          "mean of 10 s (CPU s) | load average |\n|---|---|---|---|---|---|")
    for name, runs in groups.items():
        first = [r["per_scene"][0] for r in runs]
        warm = [s for r in runs for s in r["per_scene"][1:]]
        every = [s for r in runs for s in r["per_scene"]]
        row = {"runs": len(runs), "code": sorted({r.get("code", "?") for r in runs}),
               "first_s": [f["total"] for f in first], "first_cpu_s": [f["cpu_s"] for f in first],
               "warm_median_s": float(np.median([s["total"] for s in warm])),
               "warm_median_cpu_s": float(np.median([s["cpu_s"] for s in warm])),
               "mean_all_s": float(np.mean([s["total"] for s in every])),
               "mean_all_cpu_s": float(np.mean([s["cpu_s"] for s in every])),
               "mean_all_s_per_run": [r["mean_all_s"] for r in runs],
               "sources": [[s["source"] for s in r["per_scene"]] for r in runs],
               "load_average_1min": [x for r in runs for x in (r["load_average_start"][0],
                                                               r["load_average_end"][0])]}
        rows[name] = row
        la = row["load_average_1min"]
        print(f"| {name} ({', '.join(row['code'])}) | {len(runs)} | {np.mean(row['first_s']):.2f} "
              f"({np.mean(row['first_cpu_s']):.2f}) | {row['warm_median_s']:.3f} "
              f"({row['warm_median_cpu_s']:.3f}) | "
              f"{row['mean_all_s']:.3f} ({row['mean_all_cpu_s']:.3f}) | {min(la):.1f}-{max(la):.1f} |")
    (folder / "summary.json").write_text(json.dumps(rows, indent=2))
    print(f"wrote {folder / 'summary.json'}")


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
    ap.add_argument("--summarize", type=Path, default=None, metavar="DIR",
                    help="only tabulate the tagged runs in DIR")
    args = ap.parse_args()
    if args.summarize is not None:
        summarize(args.summarize)
        return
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
    name = parse_matcher_spec(args.backend)[0]  # settings go in the JSON, not the file name
    path = args.out / f"policy_latency_{name}{'_' + args.tag if args.tag else ''}.json"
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
