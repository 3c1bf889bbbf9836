"""Play statistics and pictures, from the committed attempt log alone.

Cumulative successes per task against attempts (the paper's play figure), where the objects were
early and late in play (heatmaps: play randomises the scene by itself), per-demo bandit
statistics, and the evaluator's confusion matrix against the simulator's truth when a VLM judged.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from tether.play.bandit import UCBBandit
from tether.play.loop import LOG_NAME, PlayStats, read_log, update_bandit


def confusion(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Verdict vs simulator truth over executed, judged attempts."""
    pairs = [(bool(r["verdict"]), bool(r["truth"])) for r in records
             if r.get("executed") and r.get("verdict") is not None and r.get("truth") is not None]
    tp = sum(v and t for v, t in pairs)
    fp = sum(v and not t for v, t in pairs)
    fn = sum(t and not v for v, t in pairs)
    tn = sum(not v and not t for v, t in pairs)
    n = len(pairs)
    return {
        "n": n, "tp": tp, "fp": fp, "fn": fn, "tn": tn,
        "precision": tp / (tp + fp) if tp + fp else None,
        "recall": tp / (tp + fn) if tp + fn else None,
        "accuracy": (tp + tn) / n if n else None,
    }


def _cumulative_plot(records: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({r["task"] for r in records if r.get("task")})
    fig, ax = plt.subplots(figsize=(7, 4.2))
    x = np.arange(1, len(records) + 1)
    for t in tasks:
        y = np.cumsum([1 if r.get("task") == t and r.get("verdict") else 0 for r in records])
        ax.plot(x, y, label=t)
    total = np.cumsum([1 if r.get("verdict") else 0 for r in records])
    ax.plot(x, total, color="black", lw=2, label="all tasks")
    ax.set_xlabel("attempts")
    ax.set_ylabel("cumulative successes")
    ax.set_title("autonomous play")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _heatmaps(records: list[dict[str, Any]], path: Path, fraction: float = 0.25) -> dict[str, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(1, int(len(records) * fraction))
    early, late = records[:n], records[-n:]
    objs = sorted({k for r in records for k in r.get("scene_after", {})})
    fig, axes = plt.subplots(len(objs), 2, figsize=(7, 3.2 * len(objs)), squeeze=False)
    spread = {}
    for i, name in enumerate(objs):
        for j, (label, part) in enumerate((("start of play", early), ("end of play", late))):
            pts = np.array([r["scene_after"][name]["position"][:2] for r in part
                            if name in r.get("scene_after", {})])
            ax = axes[i, j]
            if len(pts):
                ax.hist2d(pts[:, 0], pts[:, 1], bins=12, range=[[0.3, 0.85], [-0.45, 0.45]], cmap="viridis")
                spread[f"{name}/{'start' if j == 0 else 'end'}"] = float(np.linalg.norm(pts.std(axis=0)))
            ax.set_title(f"{name}: {label}", fontsize=9)
            ax.set_xlabel("x (m)")
            ax.set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return spread


def write_report(out: str | Path) -> dict[str, Any]:
    """Write report.md, report.json, cumulative.png and heatmaps.png under ``out/report``."""
    out = Path(out)
    records = read_log(out / LOG_NAME)
    if not records:
        raise FileNotFoundError(f"{out}: no committed play attempts ({LOG_NAME} missing or empty)")
    stats = PlayStats()
    bandit = UCBBandit()
    for r in records:
        stats.add(r)
        update_bandit(bandit, r)
    rep_dir = out / "report"
    rep_dir.mkdir(parents=True, exist_ok=True)
    _cumulative_plot(records, rep_dir / "cumulative.png")
    spread = _heatmaps(records, rep_dir / "heatmaps.png")
    evaluators = sorted({str(r.get("evaluator")) for r in records if r.get("evaluator")})
    vlm_judged = any(e not in ("sim", "None") for e in evaluators)
    conf = confusion(records) if vlm_judged else None
    summary = stats.summary()
    privileged_plans = sum(bool(r.get("privileged_plan")) for r in records)
    report = {**summary, "evaluators": evaluators, "privileged_plans": privileged_plans,
              "position_spread_m": spread, "bandit": bandit.stats(), "confusion": conf}
    (rep_dir / "report.json").write_text(json.dumps(report, indent=2, default=float))
    lines = [
        "# Play report", "",
        f"{summary['attempts']} attempts, {summary['successes']} successes "
        f"({summary['success_rate']:.1%}), {summary['interventions']} interventions, "
        f"{summary['attempts_per_hour']:.0f} attempts per hour.", "",
        f"Planner calls using privileged simulator state: {privileged_plans} of {len(records)}. "
        f"Evaluators: {', '.join(evaluators) or 'none'}"
        + (" (privileged simulator predicates)" if evaluators == ["sim"] else "") + ".", "",
        "| task | attempts | successes |", "|---|---|---|",
    ]
    lines += [f"| {t} | {v['attempts']} | {v['successes']} |" for t, v in summary["per_task"].items()]
    lines += ["", f"Infeasible plans: {summary['infeasible']}; planner failures: "
              f"{summary['planner_failures']}; evaluator failures: {summary['evaluator_failures']}.", ""]
    if summary["interventions_by_cause"]:
        lines += ["Interventions by cause:", ""]
        lines += [f"- {c}: {k}" for c, k in summary["interventions_by_cause"].items()]
        lines.append("")
    if conf:
        lines += ["## Evaluator against simulator truth", "",
                  f"precision {conf['precision']}, recall {conf['recall']}, accuracy {conf['accuracy']} "
                  f"(tp {conf['tp']}, fp {conf['fp']}, fn {conf['fn']}, tn {conf['tn']})", ""]
    lines += ["## Source demos (UCB)", "", "| task | arm | rewards in window | mean | UCB |",
              "|---|---|---|---|---|"]
    for b in sorted(bandit.stats(), key=lambda b: (b["task"], -(b["mean"] or 0))):
        lines.append(f"| {b['task']} | {b['arm']} | {b['pulls_in_window']} | {b['mean']:.2f} | "
                     f"{b['ucb']:.2f} |")
    lines += ["", "![cumulative successes](cumulative.png)", "", "![object positions](heatmaps.png)", ""]
    (rep_dir / "report.md").write_text("\n".join(lines))
    return report
