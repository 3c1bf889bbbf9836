"""What the downstream results folders' ``pool.py`` scripts share: pooling per-trial logs of
``tether learn eval`` into one row, and the bar chart of such rows per task."""

from pathlib import Path

from tether.play.stats import wilson


def pool(logs: list[dict]) -> dict:
    """Successes, trials, rate, 95 % Wilson interval and per-seed successes of the logs together."""
    per_seed = [sum(int(r["success"]) for r in d["results"]) for d in logs]
    k, n = sum(per_seed), sum(len(d["results"]) for d in logs)
    return {
        "successes": k,
        "trials": n,
        "success_rate": k / n,
        "ci95": list(wilson(k, n)),
        "per_seed": per_seed,
    }


def success_bars(rows: list[dict], path: Path, target: float = 0.8) -> None:
    """One panel per task, a bar per row (its ``colour``) with its interval; dashed: the target."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(dict.fromkeys(r["task"] for r in rows))
    fig, axes = plt.subplots(
        len(tasks),
        1,
        figsize=(7.5, 1.0 + 0.45 * len(rows)),
        squeeze=False,
        gridspec_kw={"height_ratios": [sum(r["task"] == t for r in rows) for t in tasks]},
    )
    for ax, task in zip(axes[:, 0], tasks, strict=True):
        mine = [r for r in rows if r["task"] == task]
        rates = [r["success_rate"] for r in mine]
        err = [
            [r["success_rate"] - r["ci95"][0] for r in mine],
            [r["ci95"][1] - r["success_rate"] for r in mine],
        ]
        ax.barh(range(len(mine)), rates, xerr=err, color=[r["colour"] for r in mine], capsize=3)
        ax.set_yticks(
            range(len(mine)), [f"{r['row']}  {r['successes']}/{r['trials']}" for r in mine], fontsize=8
        )
        ax.axvline(target, color="k", ls="--", lw=0.8)
        ax.text(target + 0.005, -0.6, f"target {target}", fontsize=7)
        ax.set_xlim(0, 1.02)
        ax.invert_yaxis()
        ax.set_title(task, fontsize=9)
    axes[-1, 0].set_xlabel("success (95 % Wilson interval)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
