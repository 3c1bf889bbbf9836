"""Pool the committed per-trial logs of this folder into ``pooled.json`` and print the table:
``python benchmarks/results/downstream/longer/pool.py`` (reads only the files beside it)."""
import json
import sys
from pathlib import Path

here = Path(__file__).parent
sys.path.insert(0, str(here.parent))
from pooling import pool, success_bars  # noqa: E402  (../pooling.py, shared with ../spread/pool.py)

PTB, BTS = "pineapple-table-bowl", "bowl-table-shelf"


def seeds(task: str, row: str, which: tuple[int, ...] = (0, 1, 2)) -> list[str]:
    return [f"{task}-{row}-seed{s}.json" for s in which]


S5 = (0, 1, 2, 3, 4)  # the play rows also have eval seeds 3 and 4 (ninth session, extra_seeds.sh)


def play_rows(task: str) -> list[tuple[str, str, list[str], str]]:
    """The DP-on-play rows both tasks have, newest first."""
    return [
        (task, "dp-play, both play runs, 30000 + 30000 steps (warm restart, seeds 0-4)",
         seeds(task, "dp-play2runs-warm60k", S5), "C6"),
        (task, "the same, 5 DDIM steps per chunk instead of 10 (seeds 0, 1, 2)",
         seeds(task, "dp-play2runs-warm60k-ddim5"), "C8"),
        (task, "the same, 10 DDIM steps (seeds 0, 1, 2)", seeds(task, "dp-play2runs-warm60k"), "C6"),
        (task, "dp-play, both play runs (1000 attempts), 30000 steps (seeds 0-4)",
         seeds(task, "dp-play2runs-30k", S5), "C9"),
        (task, "dp-play, 30000 steps (seeds 0-4)", seeds(task, "dp-play-30k", S5), "C0"),
        (task, "dp-play, both play runs (1000 attempts), 30000 steps (seeds 0, 1, 2)",
         seeds(task, "dp-play2runs-30k"), "C9"),
        (task, "dp-play, 30000 steps (seeds 0, 1, 2)", seeds(task, "dp-play-30k"), "C0"),
        (task, "dp-play, 30000 steps (seed 0)", seeds(task, "dp-play-30k", (0,)), "C0"),
    ]


# (task, row, files, colour): each row pools its files' trials
ROWS = [
    *play_rows(PTB),
    (PTB, "the 60000-step play checkpoint executing 4 actions per chunk, not 8 (seeds 0-4)",
     seeds(PTB, "dp-play2runs-warm60k-act4", S5), "C5"),
    (PTB, "dp-demos156 (78 + 78 scripted), 30000 + 30000 steps (warm restart, seeds 0-4)",
     seeds(PTB, "dp-demos156-warm60k", S5), "C3"),
    (PTB, "the same, seeds 0, 1, 2", seeds(PTB, "dp-demos156-warm60k"), "C3"),
    (PTB, "dp-demos78, 30000 steps (seeds 0, 1, 2)", seeds(PTB, "dp-demos78-30k"), "C1"),
    (PTB, "dp-demos156 (78 + 78 scripted), 30000 steps (seeds 0, 1, 2)",
     seeds(PTB, "dp-demos156-30k"), "C3"),
    (PTB, "dp-demos78, 30000 steps (seed 0)", seeds(PTB, "dp-demos78-30k", (0,)), "C1"),
    (PTB, "dp-play, 12000 steps (seed 0)", [f"{PTB}-dp-play-12k.json"], "C0"),
    (PTB, "dp-play, block-2 features (24x32), 12000 steps (seed 0)",
     [f"{PTB}-dp-play-block2-12k-seed0.json"], "C5"),
    (PTB, "dp-play + wrist camera, 12000 steps (seed 0)", [f"{PTB}-dp-play-wrist-12k-seed0.json"], "C4"),
    (PTB, "dp-demos78, 12000 steps (seed 0)", [f"{PTB}-dp-demos78-12k.json"], "C1"),
    (PTB, "dp-demos10, 12000 steps (seed 0)", [f"{PTB}-dp-demos10-12k.json"], "C2"),
    (PTB, "tether, 10 demos (seed 0)", [f"{PTB}-tether-seed0.json"], "C7"),
    *play_rows(BTS),
    (BTS, "dp-demos171 (85 + 86 scripted), 30000 steps (seeds 0-4)", seeds(BTS, "dp-demos171-30k", S5), "C3"),
    (BTS, "tether, 10 demos (seed 0)", [f"{BTS}-tether-seed0.json"], "C7"),
]

# success against play attempts at this budget (30000 steps): the seed-1 play run alone (500
# attempts), then both runs (1000); the retrainings ``tether play --train-every 500`` would make
CURVE = {task: [(500, "dp-play-30k"), (1000, "dp-play2runs-30k")] for task in (PTB, BTS)}

rows = []
for task, name, files, colour in ROWS:
    logs = [json.loads((here / "trials" / f).read_text()) for f in files]
    rows.append({"task": task, "row": name, **pool(logs), "files": files, "colour": colour})
tasks = list(dict.fromkeys(r["task"] for r in rows))
# each curve point is the pooled row of the same files (seeds 0-4)
curve = {task: [{"attempts": attempts, **{k: r[k] for k in ("successes", "trials", "success_rate", "ci95")}}
                for attempts, row in points
                for r in rows if r["task"] == task and r["files"] == seeds(task, row, S5)]
         for task, points in CURVE.items()}
(here / "pooled.json").write_text(json.dumps({"tasks": tasks, "rows": rows, "curve": curve}, indent=2) + "\n")
print("| task | row | successes | rate | 95 % CI | per seed |\n|---|---|---|---|---|---|")
for r in rows:
    print(f"| {r['task']} | {r['row']} | {r['successes']}/{r['trials']} | {r['success_rate']:.2f} | "
          f"{r['ci95'][0]:.2f}-{r['ci95'][1]:.2f} | {r['per_seed']} |")

success_bars(rows, here / "pooled.png")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

fig, ax = plt.subplots(figsize=(5.5, 3.2))
for (task, pts), colour in zip(curve.items(), ("C0", "C1"), strict=True):
    x = [p["attempts"] for p in pts]
    y = [p["success_rate"] for p in pts]
    ax.errorbar(x, y, yerr=[[p["success_rate"] - p["ci95"][0] for p in pts],
                            [p["ci95"][1] - p["success_rate"] for p in pts]],
                marker="o", capsize=3, color=colour, label=task)
for task, colour in ((PTB, "C0"), (BTS, "C1")):  # the same 1000 attempts, twice the steps
    r = next(r for r in rows if r["task"] == task and r["files"] == seeds(task, "dp-play2runs-warm60k", S5))
    lo_err, hi_err = r["success_rate"] - r["ci95"][0], r["ci95"][1] - r["success_rate"]
    ax.errorbar([1030], [r["success_rate"]], yerr=[[lo_err], [hi_err]], marker="s", mfc="white", capsize=3,
                color=colour, ls="none", label=f"{task}, 60000 steps (warm restart)")
ax.axhline(0.8, color="k", ls="--", lw=0.8)
ax.set_xlabel("play attempts whose successes trained the DP (circles: 30000 steps)")
ax.set_ylabel("success (100 trials, 95 % CI)")
ax.set_ylim(0, 1.02)
ax.set_xticks([500, 1000])
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(here / "curve.png", dpi=120)
print(json.dumps(curve))
