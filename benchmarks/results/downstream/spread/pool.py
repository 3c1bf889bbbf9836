"""Pool the per-trial logs of the DP rows on spread-drop-off play data and compare them with the
earlier rows: ``python benchmarks/results/downstream/spread/pool.py`` (reads committed files only).

Rows: this folder's ``trials/`` (DP on the two spread play runs, ``../../play_s12/``) and, for
comparison, ``../longer/trials/`` (DP on the two demo-spot play runs and on as many scripted
demos, same budget and procedure). Every row is eval seeds 0-4 x 20 trials unless it says otherwise.
Success per trial is joined with that trial's distance to the nearest play layout
(``../../play_s12/coverage_s1s2/``: fruit and container xy as one 4-vector): the spread rows with
the spread runs' layouts, the demo-spot rows with the demo-spot runs', and the scripted rows with
the spread runs' (a control: how hard the layouts far from spread play are). Writes ``pooled.json``
and ``pooled.png`` and prints the tables; a row whose logs are not all there is listed as missing.
"""

import json
from pathlib import Path

from tether.play.stats import wilson

HERE = Path(__file__).parent
LONGER = HERE.parent / "longer" / "trials"
COVERAGE = HERE.parent.parent / "play_s12" / "coverage_s1s2"
PTB, BTS = "pineapple-table-bowl", "bowl-table-shelf"
S5 = (0, 1, 2, 3, 4)
BINS = ((0.0, 0.04), (0.04, 0.06), (0.06, 1.0))


def files(folder: Path, task: str, row: str, which: tuple[int, ...] = S5) -> list[Path]:
    return [folder / f"{task}-{row}-seed{s}.json" for s in which]


# (task, label, logs, which play layouts its trials' distances refer to, colour)
ROWS = [
    (
        PTB,
        "dp-play, spread drop-offs, 30000 + 30000 steps",
        files(HERE / "trials", PTB, "dp-spread-warm60k"),
        "spread-s1+s2",
        "C6",
    ),
    (
        PTB,
        "dp-play, demo spots, 30000 + 30000 steps",
        files(LONGER, PTB, "dp-play2runs-warm60k"),
        "demo-spots-s1+s2",
        "C0",
    ),
    (
        PTB,
        "dp-demos156 (scripted), 30000 + 30000 steps",
        files(LONGER, PTB, "dp-demos156-warm60k"),
        "spread-s1+s2",
        "C3",
    ),
    (
        PTB,
        "dp-play, spread drop-offs, 30000 steps",
        files(HERE / "trials", PTB, "dp-spread-30k"),
        "spread-s1+s2",
        "C6",
    ),
    (
        PTB,
        "dp-play, demo spots, 30000 steps",
        files(LONGER, PTB, "dp-play2runs-30k"),
        "demo-spots-s1+s2",
        "C0",
    ),
    (
        PTB,
        "dp-demos156 (scripted), 30000 steps (seeds 0-2)",
        files(LONGER, PTB, "dp-demos156-30k", (0, 1, 2)),
        "spread-s1+s2",
        "C3",
    ),
    (
        BTS,
        "dp-play, spread drop-offs, 30000 steps",
        files(HERE / "trials", BTS, "dp-spread-30k"),
        "spread-s1+s2",
        "C6",
    ),
    (
        BTS,
        "dp-play, demo spots, 30000 steps",
        files(LONGER, BTS, "dp-play2runs-30k"),
        "demo-spots-s1+s2",
        "C0",
    ),
    (BTS, "dp-demos171 (scripted), 30000 steps", files(LONGER, BTS, "dp-demos171-30k"), "spread-s1+s2", "C3"),
    (
        BTS,
        "dp-play, spread drop-offs, 30000 + 30000 steps",
        files(HERE / "trials", BTS, "dp-spread-warm60k"),
        "spread-s1+s2",
        "C6",
    ),
    (
        BTS,
        "dp-play, demo spots, 30000 + 30000 steps",
        files(LONGER, BTS, "dp-play2runs-warm60k"),
        "demo-spots-s1+s2",
        "C0",
    ),
]


def pooled_row(task: str, label: str, logs: list[Path], layouts: str, colour: str) -> dict:
    """One row: pooled successes with the Wilson interval, per seed, and per distance bin."""
    missing = [p.name for p in logs if not p.is_file()]
    out: dict = {
        "task": task,
        "row": label,
        "files": [str(p.relative_to(HERE.parent)) for p in logs],
        "colour": colour,
        "distances_to": layouts,
    }
    if missing:
        return {**out, "missing": missing}
    nearest = json.loads((COVERAGE / f"coverage_{task}.json").read_text())["runs"][layouts][
        "nearest_per_trial_m"
    ]
    per_seed, hits = [], []
    for p in logs:
        d = json.loads(p.read_text())
        assert d["task"] == task and d["trials"] == 20, p
        per_seed.append(sum(int(r["success"]) for r in d["results"]))
        hits += [(d["seed"] * 20 + r["trial"], bool(r["success"])) for r in d["results"]]
    k, n = sum(per_seed), len(hits)
    bins = []
    for lo, hi in BINS:
        inside = [ok for i, ok in hits if lo <= nearest[i] < hi]
        bins.append({"from_m": lo, "to_m": hi, "trials": len(inside), "successes": sum(inside)})
    return {
        **out,
        "successes": k,
        "trials": n,
        "success_rate": k / n,
        "ci95": list(wilson(k, n)),
        "per_seed": per_seed,
        "by_distance": bins,
    }


def main() -> None:
    rows = [pooled_row(*r) for r in ROWS]
    (HERE / "pooled.json").write_text(json.dumps({"rows": rows}, indent=1) + "\n")
    print(
        "| task | row | successes | rate | 95 % CI | per seed | trials within 4 cm of play | 4-6 cm | "
        "over 6 cm |\n|---|---|---|---|---|---|---|---|---|"
    )
    for r in rows:
        if "missing" in r:
            print(
                f"| {r['task']} | {r['row']} | not run yet ({len(r['missing'])} logs missing) | | | | | | |"
            )
            continue
        b = " | ".join(f"{x['successes']}/{x['trials']}" for x in r["by_distance"])
        print(
            f"| {r['task']} | {r['row']} | {r['successes']}/{r['trials']} | {r['success_rate']:.2f} | "
            f"{r['ci95'][0]:.2f}-{r['ci95'][1]:.2f} | {r['per_seed']} | {b} |"
        )
    print("\n(distance bins: to the spread runs' layouts, except the demo-spot rows: to theirs)")

    done = [r for r in rows if "missing" not in r]
    if not done:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(dict.fromkeys(r["task"] for r in done))
    fig, axes = plt.subplots(
        len(tasks),
        1,
        figsize=(7.5, 1.2 + 0.5 * len(done)),
        squeeze=False,
        gridspec_kw={"height_ratios": [sum(r["task"] == t for r in done) for t in tasks]},
    )
    for ax, task in zip(axes[:, 0], tasks, strict=True):
        mine = [r for r in done if r["task"] == task]
        rates = [r["success_rate"] for r in mine]
        err = [
            [r["success_rate"] - r["ci95"][0] for r in mine],
            [r["ci95"][1] - r["success_rate"] for r in mine],
        ]
        ax.barh(range(len(mine)), rates, xerr=err, color=[r["colour"] for r in mine], capsize=3)
        ax.set_yticks(
            range(len(mine)), [f"{r['row']}  {r['successes']}/{r['trials']}" for r in mine], fontsize=8
        )
        ax.axvline(0.8, color="k", ls="--", lw=0.8)
        ax.set_xlim(0, 1.02)
        ax.invert_yaxis()
        ax.set_title(task, fontsize=9)
    axes[-1, 0].set_xlabel("success (95 % Wilson interval); dashed: the 0.8 target")
    fig.tight_layout()
    fig.savefig(HERE / "pooled.png", dpi=120)


if __name__ == "__main__":
    main()
