"""Each evaluation scene's distance to the nearest training layout of *each* row's own data, and the
rows' success by it: ``python benchmarks/results/downstream/s23/coverage.py SCRIPTED_DATASET ...``.

``../s19/pool.py`` bins every row by the distance to play's layouts, so a scripted row is judged
against play's coverage, not its own. Here each row also gets its own:
- play: the starts of the 154 play successes, from the committed trajectories
  (``../../play_s19/trajectories/``);
- scripted: the starts of the scripted demos in the given LeRobot datasets (``replicate.sh``'s
  ``runs/downstream/s23/data/scripted-s{0,1}``). These are the same seeds as the first scripted
  run's demos.

A layout is fruit xy and container xy, one 4-vector, as in ``benchmarks/play_coverage.py``. The
evaluation scenes are trials 0-19 of eval seeds 0-24, laid out as ``tether learn eval`` lays them
out. It reads the simulator's record of each start only to describe the data. It writes
``coverage.json`` and ``coverage.png`` (where each row fails, over its data) beside this file.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from tether.data.trajectories import Trajectory, dataset_trajectories, load_trajectories

HERE = Path(__file__).parent
RESULTS = HERE.parents[1]
sys.path.insert(0, str(RESULTS.parent))
sys.path.insert(0, str(HERE.parent))
from pooling import by_distance  # noqa: E402  (../pooling.py)

from play_coverage import BINS, eval_layouts, nearest_distances  # noqa: E402

TASK = "pineapple-table-bowl"
SEEDS = 25
ROWS = {  # row -> (its logs, whose layouts are its own)
    "play, first run": (RESULTS / "downstream/s19/trials", "dp-spread-warm60k", "play"),
    "scripted, first run": (RESULTS / "downstream/s19/trials", "dp-demos154-s20-warm60k", "scripted"),
    "play, second run": (HERE / "trials", "dp-play-r2-60k", "play"),
    "scripted, second run": (HERE / "trials", "dp-scripted-r2-60k", "scripted"),
}


def layouts(trajectories: list[Trajectory]) -> np.ndarray:
    """(n, 4) fruit xy and container xy at each episode's start (the simulator's record)."""
    out = []
    for t in trajectories:
        m = t.episode.metadata
        objs, roles = m["initial_objects"], m["roles"]
        out.append((*objs[roles["fruit"]]["position"][:2], *objs[roles["container"]]["position"][:2]))
    return np.array(out)


def successes(folder: Path, name: str) -> np.ndarray | None:
    """Per-scene success (index seed * 20 + trial) of a row, or None while its logs are incomplete."""
    out = np.zeros(SEEDS * 20, bool)
    for s in range(SEEDS):
        p = folder / f"{TASK}-{name}-seed{s}.json"
        if not p.is_file():
            return None
        for r in json.loads(p.read_text())["results"]:
            out[s * 20 + r["trial"]] = bool(r["success"])
    return out


def figure(ev: np.ndarray, own: dict[str, np.ndarray], results: dict[str, tuple[np.ndarray, str]],
           path: Path) -> None:
    """One panel per row: the fruit's start in every evaluation scene (success or failure) over the
    fruit's starts in the row's own training data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 4.4), squeeze=False,
                             sharex=True, sharey=True)
    for ax, (row, (ok, mine)) in zip(axes[0], results.items(), strict=True):
        data = own[mine]
        ax.scatter(data[:, 0], data[:, 1], s=60, c="0.85", marker="o", label=f"{mine} data ({len(data)})")
        ax.scatter(ev[ok, 0], ev[ok, 1], s=8, c="C2", label=f"success ({ok.sum()})")
        ax.scatter(ev[~ok, 0], ev[~ok, 1], s=18, c="C3", marker="x", label=f"failure ({(~ok).sum()})")
        ax.set_title(row)
        ax.set_xlabel("fruit start x (m)")
        ax.set_aspect("equal")
        ax.legend(fontsize=7, loc="lower left")
    axes[0][0].set_ylabel("fruit start y (m)")
    fig.suptitle(f"{TASK}: 60000-step DP, 500 evaluation scenes (eval seeds 0-24)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(datasets: list[str]) -> None:
    if not datasets:
        raise SystemExit("give the scripted demo datasets (LeRobot folders) as arguments")
    files = sorted((RESULTS / "play_s19" / "trajectories").glob("*.npz"))
    play = [t for p in files for t in load_trajectories(p) if t.episode.task == TASK]
    scripted = [t for d in datasets for t in dataset_trajectories(d, tasks=[TASK], successes_only=True)]
    own = {"play": layouts(play), "scripted": layouts(scripted)}
    ev = eval_layouts(TASK, SEEDS)
    dist = {k: nearest_distances(v, ev) for k, v in own.items()}
    out: dict = {"task": TASK, "eval_seeds": SEEDS, "layouts": {k: len(v) for k, v in own.items()},
                 "scripted_datasets": datasets, "bins_m": BINS,
                 "within_4_6cm": {k: [round(float((d < x).mean()), 3) for x in (0.04, 0.06)]
                                  for k, d in dist.items()},
                 "nearest_per_trial_m": {k: d.round(4).tolist() for k, d in dist.items()}, "rows": {}}
    print(f"layouts: play {len(own['play'])}, scripted {len(own['scripted'])}")
    for k, d in dist.items():
        print(f"eval scenes within 4 / 6 cm of {k}'s layouts: "
              f"{(d < 0.04).mean():.2f} / {(d < 0.06).mean():.2f}")
    both = (dist["play"] < 0.04) & (dist["scripted"] < 0.04)
    print(f"within 4 cm of both: {both.sum()}")
    results: dict[str, tuple[np.ndarray, str]] = {}
    print("\n| row | by distance to play's layouts | by distance to its own data's | within 4 cm of both |")
    print("|---|---|---|---|")
    for row, (folder, name, mine) in ROWS.items():
        ok = successes(folder, name)
        if ok is None:
            print(f"| {row} | not run yet | | |")
            continue
        r = {"successes": int(ok.sum()), "by_play": by_distance(dist["play"], ok),
             "by_own": by_distance(dist[mine], ok),
             "within_4cm_of_both": [int(ok[both].sum()), int(both.sum())]}
        out["rows"][row] = r
        results[row] = (ok, mine)
        cell = lambda bins: ", ".join(f"{b['successes']}/{b['trials']}" for b in bins)  # noqa: E731
        print(f"| {row} | {cell(r['by_play'])} | {cell(r['by_own'])} | {ok[both].sum()}/{both.sum()} |")
    (HERE / "coverage.json").write_text(json.dumps(out, indent=1) + "\n")
    if results:
        figure(ev, own, results, HERE / "coverage.png")


if __name__ == "__main__":
    main(sys.argv[1:])
