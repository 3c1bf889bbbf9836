"""Pool the committed per-trial logs of this folder into ``pooled.json`` and print the table:
``python benchmarks/results/downstream/longer/pool.py`` (reads only the files beside it)."""
import json
from pathlib import Path

from tether.play.stats import wilson

here = Path(__file__).parent
SEEDS = [f"pineapple-table-bowl-dp-play-30k-seed{s}.json" for s in (0, 1, 2)]
rows = []
for name, files in {
    "dp-play, 30000 steps (seeds 0, 1, 2)": SEEDS,
    "dp-play, 30000 steps (seed 0)": ["pineapple-table-bowl-dp-play-30k-seed0.json"],
    "dp-play, 12000 steps (seed 0)": ["pineapple-table-bowl-dp-play-12k.json"],
    "dp-demos78, 12000 steps (seed 0)": ["pineapple-table-bowl-dp-demos78-12k.json"],
    "dp-demos10, 12000 steps (seed 0)": ["pineapple-table-bowl-dp-demos10-12k.json"],
    "tether, 10 demos (seed 0)": ["pineapple-table-bowl-tether-seed0.json"],
}.items():
    logs = [json.loads((here / "trials" / f).read_text()) for f in files]
    per_seed = [sum(int(r["success"]) for r in d["results"]) for d in logs]
    k, n = sum(per_seed), sum(len(d["results"]) for d in logs)
    lo, hi = wilson(k, n)
    rows.append({"row": name, "successes": k, "trials": n, "success_rate": k / n, "ci95": [lo, hi],
                 "per_seed": per_seed, "files": files})
(here / "pooled.json").write_text(json.dumps({"task": "pineapple-table-bowl", "rows": rows}, indent=2) + "\n")
print("| row | successes | rate | 95 % CI | per seed |\n|---|---|---|---|---|")
for r in rows:
    print(f"| {r['row']} | {r['successes']}/{r['trials']} | {r['success_rate']:.2f} | "
          f"{r['ci95'][0]:.2f}-{r['ci95'][1]:.2f} | {r['per_seed']} |")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

fig, ax = plt.subplots(figsize=(7.5, 3.6))
rates = [r["success_rate"] for r in rows]
err = [[r["success_rate"] - r["ci95"][0] for r in rows], [r["ci95"][1] - r["success_rate"] for r in rows]]
ax.barh(range(len(rows)), rates, xerr=err, color=["C0", "C0", "C0", "C1", "C2", "C7"], capsize=3)
ax.set_yticks(range(len(rows)), [f"{r['row']}  {r['successes']}/{r['trials']}" for r in rows], fontsize=8)
ax.axvline(0.8, color="k", ls="--", lw=0.8)
ax.text(0.805, -0.6, "target 0.8", fontsize=7)
ax.set_xlim(0, 1.02)
ax.invert_yaxis()
ax.set_xlabel("success on pineapple-table-bowl (95 % Wilson interval)")
fig.tight_layout()
fig.savefig(here / "pooled.png", dpi=120)
