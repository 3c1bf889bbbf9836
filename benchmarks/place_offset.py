"""How far from the container's axis warped pineapple-table-bowl rollouts let go of the fruit.

    python benchmarks/place_offset.py --demos DIR --out runs/bench/place [--trials 30] [--seed 100]
        [--config FILE] [--correspondence sift]

Play's interventions are mostly a pineapple that falls over in the bowl because the warped release
point lands too near the wall. This runs seeded trials of the policy (as ``tether eval`` does),
records them, and reads, from each recorded action sequence, where the gripper opened relative to
the bowl's starting position; success and "lying" come from the simulator's state.
``benchmarks/bowl_stability.py`` says how large an offset the bowl tolerates.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np

from tether.data import EpisodeDataset
from tether.dropoff import release_waypoints
from tether.sim.config import load_config
from tether.sim.evaluation import evaluate_policy
from tether.sim.tasks import LYING_COS
from tether.sim.world import ObjectPose
from tether.summary import toggle_waypoints

TASK = "pineapple-table-bowl"


def release_offset(actions: np.ndarray, container_xy: np.ndarray) -> float:
    """Horizontal distance (m) from the container's axis to the TCP where the gripper last opened."""
    toggles = toggle_waypoints(actions)
    opened = release_waypoints(actions, toggles)
    if not opened:
        return float("nan")
    return float(np.linalg.norm(actions[toggles[opened[-1]], :2] - container_xy))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path("runs/bench/place"))
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--correspondence", default="sift")
    args = ap.parse_args()

    cfg = load_config(args.config)
    rec = args.out / f"rollouts-seed{args.seed}"
    if rec.exists():
        shutil.rmtree(rec)  # a fresh record of exactly these trials
    evaluate_policy(TASK, args.demos, trials=args.trials, seed=args.seed, correspondence=args.correspondence,
                    record_dir=rec, config=cfg)
    ds = EpisodeDataset.open(rec)
    rows = []
    for i in range(len(ds)):
        ep = ds.read(i, load_frames=False)
        md = ep.metadata
        bowl = np.asarray(md["initial_objects"][md["roles"]["container"]]["position"])
        fruit = md["final_objects"][md["roles"]["fruit"]]
        up_z = ObjectPose(np.asarray(fruit["position"]), np.asarray(fruit["quat"])).up[2]
        rows.append({"trial": i, "offset_m": release_offset(ep.actions, bowl[:2]),
                     "success": bool(ep.success), "lying": bool(up_z < LYING_COS),
                     "source_episode": md.get("source_episode")})
    off = np.array([r["offset_m"] for r in rows])
    pct = np.nanpercentile(off, [50, 75, 90, 100]).round(4).tolist()
    summary = {
        "task": TASK, "demos": str(args.demos), "config": cfg.source, "scene": cfg.fingerprint(),
        "correspondence": args.correspondence, "seed": args.seed, "trials": len(rows),
        "successes": sum(r["success"] for r in rows), "lying": sum(r["lying"] for r in rows),
        "offset_percentiles_m": dict(zip(("p50", "p75", "p90", "max"), pct, strict=True)),
        "rows": rows,
    }
    print("| trials | successes | fruit lying | offset p50 | p75 | p90 | max |")
    print("|---|---|---|---|---|---|---|")
    p = summary["offset_percentiles_m"]
    print(f"| {len(rows)} | {summary['successes']} | {summary['lying']} | {p['p50']:.3f} | {p['p75']:.3f} | "
          f"{p['p90']:.3f} | {p['max']:.3f} |")
    path = args.out / f"place_offset_seed{args.seed}.json"
    path.write_text(json.dumps(summary, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
