"""Does the play data cover the evaluation's scenes? From committed files only:

    MUJOCO_GL=egl python benchmarks/results/downstream/longer/coverage.py [TASK]

TASK: pineapple-table-bowl (default; the 60000-step rows) or bowl-table-shelf (the 30000-step rows).

Play layouts: the object positions before every successful attempt at TASK of the two
vision play runs (`../../play_v11/vision_s{1,2}/play_log.jsonl.gz`, the simulator's record, read
here only to describe the data). Evaluation layouts: trials 0-19 of eval seeds 0-4, laid out as
`tether learn eval` lays them out. Success per trial: the DP on play data and the DP on as many
scripted demos, at the same budget (`trials/`). Writes `coverage[_TASK].json` and `.png`.
"""

import gzip
import json
import sys
from pathlib import Path

import numpy as np

from tether.sim.evaluation import trial_rng
from tether.sim.world import SimWorld

HERE = Path(__file__).parent
TASK = sys.argv[1] if len(sys.argv) > 1 else "pineapple-table-bowl"
ROWS = {"pineapple-table-bowl": {"dp-play": "dp-play2runs-warm60k", "dp-demos156": "dp-demos156-warm60k"},
        "bowl-table-shelf": {"dp-play": "dp-play2runs-30k", "dp-demos171": "dp-demos171-30k"}}[TASK]
SUFFIX = "" if TASK == "pineapple-table-bowl" else f"_{TASK}"
play = []
for run in ("vision_s1", "vision_s2"):
    with gzip.open(HERE.parents[1] / "play_v11" / run / "play_log.jsonl.gz", "rt") as f:
        for line in f:
            r = json.loads(line)
            if (r.get("act") or {}).get("task") == TASK and r["truth"]["success"]:
                b = r["truth"]["before"]
                play.append((*b["fruit"]["position"][:2], *b["container"]["position"][:2]))
play_xy = np.array(play)
world = SimWorld(render=False, cameras=[])
ev = []
for s in range(5):
    for t in range(20):
        world.truth.reset_scene(trial_rng(s, t), TASK)
        p = world.truth.object_poses()
        ev.append((*p["pineapple"].position[:2], *p["bowl"].position[:2]))
world.close()
ev_xy = np.array(ev)


def outcomes(row: str) -> np.ndarray:
    out = []
    for s in range(5):
        d = json.loads((HERE / "trials" / f"{TASK}-{row}-seed{s}.json").read_text())
        out += [r["success"] for r in sorted(d["results"], key=lambda r: r["trial"])]
    return np.array(out)


rows = {name: outcomes(row) for name, row in ROWS.items()}
demo_name = next(k for k in rows if k != "dp-play")
nearest = np.array([np.min(np.linalg.norm(play_xy - e, axis=1)) for e in ev_xy])
spread = {name: {"play_mean": float(play_xy[:, i].mean()), "play_std": float(play_xy[:, i].std()),
                 "eval_mean": float(ev_xy[:, i].mean()), "eval_std": float(ev_xy[:, i].std())}
          for i, name in enumerate(("fruit_x", "fruit_y", "bowl_x", "bowl_y"))}
bins = []
print(f"play successes: {len(play_xy)}; evaluation trials: {len(ev_xy)}\n")
print("| object, axis | play mean ± std (m) | evaluation mean ± std (m) |\n|---|---|---|")
for k, v in spread.items():
    play_s = f"{v['play_mean']:.3f} ± {v['play_std']:.3f}"
    print(f"| {k} | {play_s} | {v['eval_mean']:.3f} ± {v['eval_std']:.3f} |")
print(f"\n| nearest play layout (fruit and bowl xy, m) | trials | DP on play | {demo_name} |")
print("|---|---|---|---|")
for lo, hi in ((0.0, 0.04), (0.04, 0.06), (0.06, 1.0)):
    m = (nearest >= lo) & (nearest < hi)
    b = {"from_m": lo, "to_m": hi, "trials": int(m.sum()),
         **{k: int(v[m].sum()) for k, v in rows.items()}}
    bins.append(b)
    print(f"| {lo:.2f}–{hi:.2f} | {m.sum()} | {b['dp-play']}/{m.sum()} = {rows['dp-play'][m].mean():.2f} | "
          f"{b[demo_name]}/{m.sum()} = {rows[demo_name][m].mean():.2f} |")
(HERE / f"coverage{SUFFIX}.json").write_text(json.dumps({"spread": spread, "bins": bins,
                                                 "nearest_m": nearest.tolist(), "play_layouts": len(play_xy)},
                                                indent=1))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), sharex=True, sharey=True)
for ax, (name, ok) in zip(axes, rows.items(), strict=True):
    for cols, label in (((0, 1), "pineapple"), ((2, 3), "bowl")):
        ax.scatter(play_xy[:, cols[1]], play_xy[:, cols[0]], s=8, c="0.75", label=f"play: {label}")
    for cols, marker in (((0, 1), "o"), ((2, 3), "s")):
        ax.scatter(ev_xy[ok, cols[1]], ev_xy[ok, cols[0]], s=22, marker=marker, facecolors="none",
                   edgecolors="tab:green")
        ax.scatter(ev_xy[~ok, cols[1]], ev_xy[~ok, cols[0]], s=28, marker=marker, c="tab:red")
    ax.set_title(f"{name}: {int(ok.sum())}/{len(ok)} (green: success, red: failure)")
    ax.set_xlabel("y on the table (m)")
    ax.invert_xaxis()
axes[0].set_ylabel("x on the table (m)")
axes[0].legend(loc="lower left", fontsize=8)
fig.suptitle(f"{TASK}: evaluation layouts (circles: pineapple, squares: bowl) "
             "against the play successes' layouts (grey)")
fig.tight_layout()
fig.savefig(HERE / f"coverage{SUFFIX}.png", dpi=110)
