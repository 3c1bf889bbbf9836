"""What the downstream results folders' ``pool.py`` scripts share: pooling per-trial logs of
``tether learn eval`` into one row (also by each trial's distance to the nearest play layout), the
table of such rows, and their bar chart per task."""

import json
import re
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from tether.play.stats import newcombe, wilson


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


BINS = ((0.0, 0.04), (0.04, 0.06), (0.06, 1.0))  # m from a trial's layout to the nearest play layout


def load_logs(task: str, logs: list[Path]) -> list[dict]:
    """The per-trial logs at ``logs``, read once, each checked to hold 20 trials of ``task``."""
    data = [json.loads(p.read_text()) for p in logs]
    for p, d in zip(logs, data, strict=True):
        if d["task"] != task or d["trials"] != 20:
            raise SystemExit(f"{p}: expected 20 trials of {task}, got {d['trials']} of {d['task']}")
    return data


def distance_row(data: list[dict], nearest: list[float]) -> dict:
    """:func:`pool` of the logs ``data`` (from :func:`load_logs`) and its successes per distance bin;
    ``nearest[seed * 20 + trial]`` is that trial's distance to the nearest play layout."""
    hits = [(nearest[d["seed"] * 20 + r["trial"]], bool(r["success"])) for d in data for r in d["results"]]
    return {**pool(data), "by_distance": by_distance([m for m, _ in hits], [ok for _, ok in hits])}


def by_distance(dist: Sequence[float], ok: Sequence[bool]) -> list[dict]:
    """Trials and successes in each distance bin (:data:`BINS`), trial ``i`` at ``dist[i]`` metres."""
    bins = []
    for lo, hi in BINS:
        inside = [bool(k) for m, k in zip(dist, ok, strict=True) if lo <= m < hi]
        bins.append({"from_m": lo, "to_m": hi, "trials": len(inside), "successes": sum(inside)})
    return bins


def failure_kinds(data: list[dict]) -> dict[str, int]:
    """How the failed trials of the logs ``data`` failed, by the evaluation's reason with distances taken out
    (``"pineapple ended at table, not bowl"``: never lifted or dropped; ``... at fallen``: knocked over)."""
    kinds: Counter[str] = Counter()
    for d in data:
        for r in d["results"]:
            if not r["success"]:
                kinds[re.sub(r"\(moved [0-9.]+ m\)", "(moved)", r.get("reason", "unknown"))] += 1
    return dict(kinds.most_common())


def print_failure_table(rows: list[dict]) -> None:
    """The ``failures`` (:func:`failure_kinds`) of the rows that have them, one line per row."""
    print("\n| task | row | failures, by kind |\n|---|---|---|")
    for r in rows:
        if "failures" in r:
            kinds = "; ".join(f"{n} {k}" for k, n in r["failures"].items()) or "none"
            print(f"| {r['task']} | {r['row']} | {kinds} |")


def compare(
    rows: list[dict], label: str, task: str, row: str, baseline: str, margin: float | None = 0.05
) -> dict:
    """``row`` minus ``baseline`` (two rows of ``task`` by label): the difference of the pooled rates,
    its 95 % Newcombe interval, and whether ``row`` is at most ``margin`` below (issue 11's target) or,
    with ``margin=None``, whether it is clearly above (the interval excludes 0)."""
    a, b = (next(r for r in rows if r["task"] == task and r["row"] == x) for x in (row, baseline))
    out: dict = {"label": label, "task": task, "row": row, "baseline": baseline, "margin": margin}
    if "missing" in a or "missing" in b:
        return {**out, "missing": True}
    d = a["success_rate"] - b["success_rate"]
    ci = newcombe(a["successes"], a["trials"], b["successes"], b["trials"])
    met = ci[0] > 0 if margin is None else d >= -margin - 1e-9
    return {**out, "difference": round(d, 4), "ci95": [round(x, 4) for x in ci], "met": bool(met)}


def print_comparisons(comparisons: list[dict]) -> None:
    """:func:`compare` results, one line each (by their ``label``)."""
    print("\n| task | comparison | difference | 95 % CI (Newcombe) | target |")
    print("|---|---|---|---|---|")
    for c in comparisons:
        what = c["label"]
        if c.get("missing"):
            print(f"| {c['task']} | {what} | not run yet | | |")
            continue
        lo, hi = c["ci95"]
        if c["margin"] is None:
            verdict = "clearly above: met" if c["met"] else "not clearly above: missed"
        else:
            short = -c["difference"] - c["margin"]
            verdict = f"at most {c['margin']} below: " + ("met" if c["met"] else f"missed by {short:.2f}")
        print(f"| {c['task']} | {what} | {c['difference']:+.2f} | {lo:+.2f} to {hi:+.2f} | {verdict} |")


def print_distance_table(rows: list[dict], footnote: str) -> None:
    """The rows of :func:`distance_row` (or ``missing``) as a Markdown table, then ``footnote``."""
    print(
        "| task | row | successes | rate | 95 % CI | per seed | trials within 4 cm of play | 4-6 cm | "
        "over 6 cm |\n|---|---|---|---|---|---|---|---|---|"
    )
    for r in rows:
        if "missing" in r:
            print(f"| {r['task']} | {r['row']} | not run yet ({len(r['missing'])} logs missing) |" + " |" * 6)
            continue
        b = " | ".join(f"{x['successes']}/{x['trials']}" for x in r["by_distance"])
        print(
            f"| {r['task']} | {r['row']} | {r['successes']}/{r['trials']} | {r['success_rate']:.2f} | "
            f"{r['ci95'][0]:.2f}-{r['ci95'][1]:.2f} | {r['per_seed']} | {b} |"
        )
    print(f"\n{footnote}")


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
