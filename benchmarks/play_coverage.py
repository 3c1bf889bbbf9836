"""Does play's data cover the scenes a downstream policy is evaluated on?

    MUJOCO_GL=egl python benchmarks/play_coverage.py --task pineapple-table-bowl \
        --run demo-spots=runs/a/play_log.jsonl.gz,runs/b/play_log.jsonl.gz --run spread=... \
        [--attempts 500] --out benchmarks/results/play_s12/coverage

Play layouts: the object positions before every successful attempt at TASK in the given play logs
(the simulator's record of each attempt, read here only to describe the data; nothing in play used
it). Evaluation layouts: trials 0-19 of eval seeds 0 to ``--eval-seeds`` - 1 (default 5), laid out
as ``tether learn eval`` lays them out. For every run set: the spread of each object's position, and
each evaluation layout's distance to the nearest play layout (fruit and container xy together, as
one 4-vector).
A table, JSON and a figure under ``--out``.
"""

from __future__ import annotations

import argparse
import gzip
import json
from pathlib import Path

import numpy as np

from tether.sim.evaluation import trial_rng
from tether.sim.world import SimWorld

BINS = ((0.0, 0.04), (0.04, 0.06), (0.06, 1.0))


def play_layouts(logs: list[Path], task: str, attempts: int | None) -> np.ndarray:
    """(n, 4) fruit xy and container xy before each true success at ``task``."""
    out = []
    for log in logs:
        opener = gzip.open if log.suffix == ".gz" else open
        with opener(log, "rt") as f:
            for line in f:
                r = json.loads(line)
                if attempts is not None and r["attempt"] >= attempts:
                    continue
                if (r.get("act") or {}).get("task") == task and (r.get("truth") or {}).get("success"):
                    b = r["truth"]["before"]
                    out.append((*b["fruit"]["position"][:2], *b["container"]["position"][:2]))
    if not out:
        raise SystemExit(f"no successful {task} attempts in {', '.join(map(str, logs))}")
    return np.array(out)


def eval_layouts(task: str, seeds: int = 5, trials: int = 20) -> np.ndarray:
    world = SimWorld(render=False, cameras=[])
    try:
        ev = []
        for s in range(seeds):
            for t in range(trials):
                world.truth.reset_scene(trial_rng(s, t), task)
                p = world.truth.object_poses()
                ev.append((*p[world.fruit].position[:2], *p[world.container].position[:2]))
        return np.array(ev)
    finally:
        world.close()


def nearest_distances(layouts: np.ndarray, ev: np.ndarray) -> np.ndarray:
    """Each evaluation layout's distance (m) to the nearest of ``layouts`` (both (n, 4))."""
    return np.linalg.norm(ev[:, None] - layouts[None], axis=2).min(axis=1)


def summarise(play: np.ndarray, ev: np.ndarray) -> dict:
    nearest = nearest_distances(play, ev)
    axes = ("fruit_x", "fruit_y", "container_x", "container_y")
    return {
        "play_layouts": len(play),
        "std_m": {a: float(play[:, i].std()) for i, a in enumerate(axes)},
        "nearest_m": {"median": float(np.median(nearest)), "p90": float(np.quantile(nearest, 0.9))},
        "bins": [{"from_m": lo, "to_m": hi, "share": float(((nearest >= lo) & (nearest < hi)).mean())}
                 for lo, hi in BINS],
        "nearest_per_trial_m": nearest.round(4).tolist(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="pineapple-table-bowl")
    ap.add_argument("--run", action="append", required=True, help="NAME=LOG[,LOG...] (repeatable)")
    ap.add_argument("--attempts", type=int, default=None, help="only each log's first N attempts")
    ap.add_argument("--eval-seeds", type=int, default=5, help="evaluation seeds 0..N-1, 20 trials each")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    if args.eval_seeds < 1:
        ap.error("--eval-seeds must be at least 1")
    runs = {}
    for spec in args.run:
        name, _, logs = spec.partition("=")
        runs[name] = play_layouts([Path(p) for p in logs.split(",")], args.task, args.attempts)
    ev = eval_layouts(args.task, args.eval_seeds)
    axes = ("fruit_x", "fruit_y", "container_x", "container_y")
    result = {"task": args.task, "attempts_per_log": args.attempts, "eval_seeds": args.eval_seeds,
              "eval": {"layouts": len(ev), "std_m": {a: float(ev[:, i].std()) for i, a in enumerate(axes)}},
              "runs": {name: summarise(play, ev) for name, play in runs.items()}}
    print(f"{args.task}: {len(ev)} evaluation layouts (eval seeds 0-{args.eval_seeds - 1})\n")
    print("| run | play layouts | std fruit x / y (m) | std container x / y (m) | nearest, median (m) | "
          "eval layouts within 4 cm | 4-6 cm | over 6 cm |")
    print("|---|---|---|---|---|---|---|---|")
    e = result["eval"]["std_m"]
    print(f"| evaluation | {len(ev)} | {e['fruit_x']:.3f} / {e['fruit_y']:.3f} | "
          f"{e['container_x']:.3f} / {e['container_y']:.3f} | | | | |")
    for name, r in result["runs"].items():
        s, b = r["std_m"], r["bins"]
        print(f"| {name} | {r['play_layouts']} | {s['fruit_x']:.3f} / {s['fruit_y']:.3f} | "
              f"{s['container_x']:.3f} / {s['container_y']:.3f} | {r['nearest_m']['median']:.3f} | "
              f"{b[0]['share']:.2f} | {b[1]['share']:.2f} | {b[2]['share']:.2f} |")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"coverage_{args.task}.json").write_text(json.dumps(result, indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, len(runs), figsize=(5.2 * len(runs), 4.8), sharex=True, sharey=True,
                            squeeze=False)
    for ax, (name, play) in zip(axs[0], runs.items(), strict=True):
        ax.scatter(ev[:, 1], ev[:, 0], s=14, facecolors="none", edgecolors="tab:green", label="eval: fruit")
        ax.scatter(ev[:, 3], ev[:, 2], s=14, marker="s", facecolors="none", edgecolors="tab:blue",
                   label="eval: container")
        ax.scatter(play[:, 1], play[:, 0], s=6, c="tab:orange", label="play: fruit")
        ax.scatter(play[:, 3], play[:, 2], s=6, c="0.3", label="play: container")
        ax.set_title(f"{name}: {len(play)} play layouts")
        ax.set_xlabel("y on the table (m)")
        ax.invert_xaxis()
    axs[0][0].set_ylabel("x on the table (m)")
    axs[0][0].legend(loc="lower left", fontsize=7)
    fig.suptitle(f"{args.task}: layouts before play's successes against the evaluation's")
    fig.tight_layout()
    fig.savefig(args.out / f"coverage_{args.task}.png", dpi=110)
    print(f"\nwrote {args.out}/coverage_{args.task}.json and .png")


if __name__ == "__main__":
    main()
