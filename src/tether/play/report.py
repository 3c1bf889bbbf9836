"""Play statistics and pictures, from the committed attempt log alone.

The headline says both what the judge decided (what play acted on and stored) and, in
simulation, what was true (the simulator's predicates, which only score), with the judge's
precision and recall against the truth. Cumulative successes per task against attempts (the
paper's play figure), where the objects were early and late in play (heatmaps, from the
simulator's record), per-demo bandit statistics, and where the time went.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from tether.learn.schedule import curve
from tether.play.bandit import UCBBandit
from tether.play.loop import update_bandit
from tether.play.record import LOG_NAME, AttemptRecord, read_log
from tether.play.stats import (
    PlayStats,
    confusion,
    detector_scores,
    estimate_scores,
    planner_scores,
    truth_intervention_events,
    wilson,
)


def _cumulative_plot(records: list[AttemptRecord], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({r.task for r in records if r.task})
    fig, ax = plt.subplots(figsize=(7, 4.2))
    x = np.arange(1, len(records) + 1)
    for t in tasks:
        y = np.cumsum([1 if r.task == t and r.success else 0 for r in records])
        ax.plot(x, y, label=t)
    total = np.cumsum([1 if r.success else 0 for r in records])
    ax.plot(x, total, color="black", lw=2, label="all tasks (judged)")
    if any(r.truth is not None for r in records):
        true = np.cumsum([1 if r.truth is not None and r.truth.success else 0 for r in records])
        ax.plot(x, true, color="black", lw=1, ls="--", label="all tasks (simulator truth)")
    ax.set_xlabel("attempts")
    ax.set_ylabel("cumulative successes")
    ax.set_title("autonomous play")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _heatmaps(records: list[AttemptRecord], path: Path, fraction: float = 0.25) -> dict[str, float]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = [r.truth.scene for r in records if r.truth is not None and r.truth.scene]
    if not scenes:
        return {}
    n = max(1, int(len(scenes) * fraction))
    early, late = scenes[:n], scenes[-n:]
    objs = sorted({k for sc in scenes for k in sc})
    fig, axes = plt.subplots(len(objs), 2, figsize=(7, 3.2 * len(objs)), squeeze=False)
    spread = {}
    for i, name in enumerate(objs):
        for j, (label, part) in enumerate((("start of play", early), ("end of play", late))):
            pts = np.array([sc[name]["position"][:2] for sc in part if name in sc])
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


def _components(records: list[AttemptRecord]) -> dict[str, dict[str, int]]:
    """Which planner / judge / matcher / detector ran, how often, and whether it was privileged."""
    out: dict[str, Counter[str]] = {"planner": Counter(), "judge": Counter(), "correspondence": Counter(),
                                    "detector": Counter()}
    for r in records:
        out["planner"][f"{r.plan.planner}{' (privileged)' if r.plan.privileged else ''}"] += 1
        out["detector"][f"{r.detector}{' (privileged)' if r.detector_privileged else ''}"] += 1
        if r.act is not None:
            out["correspondence"][f"{r.act.correspondence}{' (privileged)' if r.act.privileged else ''}"] += 1
        if r.judge is not None:
            out["judge"][f"{r.judge.judge}{' (privileged)' if r.judge.privileged else ''}"] += 1
    return {k: dict(v) for k, v in out.items()}


def _rate(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k}/{n} ({k / n:.1%}, 95 % CI {lo:.1%}–{hi:.1%})" if n else "0/0"


def build_report(records: list[AttemptRecord]) -> dict[str, Any]:
    stats = PlayStats.of(records)
    bandit = UCBBandit()
    for r in records:
        update_bandit(bandit, r)
    s = stats.summary()
    n = s["attempts"]
    s["success_ci95"] = wilson(s["successes"], n)
    if s["true_successes"] is not None:
        s["true_success_ci95"] = wilson(s["true_successes"], stats.with_truth)
    s["interventions_ci95"] = wilson(s["interventions"], n)
    if s["interventions_truth"] is not None:
        s["interventions_truth_ci95"] = wilson(s["interventions_truth"], stats.with_truth)
    if s["interventions_truth"] is not None:
        events = truth_intervention_events(records)
        s["intervention_events_truth"] = events
        s["intervention_events_truth_ci95"] = wilson(events, n)
    return {**s, "components": _components(records), "confusion": confusion(records),
            "estimate": estimate_scores(records), "planner_scores": planner_scores(records),
            "detector_scores": detector_scores(records), "bandit": bandit.stats()}


def write_report(out: str | Path) -> dict[str, Any]:
    """Write report.md, report.json, cumulative.png and heatmaps.png under ``out/report``."""
    out = Path(out)
    records = read_log(out / LOG_NAME)
    if not records:
        raise FileNotFoundError(f"{out}: no committed play attempts ({LOG_NAME} missing or empty)")
    report = build_report(records)
    rep_dir = out / "report"
    rep_dir.mkdir(parents=True, exist_ok=True)
    _cumulative_plot(records, rep_dir / "cumulative.png")
    report["position_spread_m"] = _heatmaps(records, rep_dir / "heatmaps.png")
    report["downstream"] = curve(out)  # Diffusion Policies retrained as play went on (--train-every)
    (rep_dir / "report.json").write_text(json.dumps(report, indent=2, default=float))
    n = report["attempts"]
    lines = ["# Play report", "",
             f"{n} attempts in {report['wall_s'] / 3600:.2f} h of wall-clock "
             f"({report['attempts_per_hour']:.0f} attempts per hour, start to end).", "",
             f"- judged successes (what play acted on and stored): {_rate(report['successes'], n)}"]
    if report["true_successes"] is not None:
        lines.append(f"- true successes (the simulator's predicates; they only score): "
                     f"{_rate(report['true_successes'], n)}")
    lines += [f"- unjudged rollouts (the judge failed; stored as unjudged): {report['unjudged']}",
              f"- interventions (detected, scene reset): {_rate(report['interventions'], n)}"]
    if report["interventions_truth"] is not None:
        lines.append(f"- interventions needed by truth (events: a need that persists is one): "
                     f"{_rate(report['intervention_events_truth'], n)}; attempts that ended needing one: "
                     f"{report['interventions_truth']}")
    lines += ["", "Components (how many attempts each ran in; privileged ones read simulator truth):", ""]
    for kind, names in report["components"].items():
        lines.append(f"- {kind}: " + (", ".join(f"{k} ×{v}" for k, v in names.items()) or "none"))
    lines += ["", "| task | attempts | judged successes | true successes |", "|---|---|---|---|"]
    lines += [f"| {t} | {v['attempts']} | {v['successes']} | "
              f"{v['true_successes'] if report['true_successes'] is not None else '–'} |"
              for t, v in report["per_task"].items()]
    lines += ["", f"Infeasible attempts: {report['infeasible']}; aborted rollouts: {report['aborted']}; "
              f"planner failures: {report['planner_failures']} (retries {report['planner_retries']}); "
              f"judge failures: {report['evaluator_failures']} (retries {report['evaluator_retries']}); "
              f"empty plans: {report['empty_plans']}.", ""]
    conf = report["confusion"]
    if conf["n"]:
        def f(x: float | None) -> str:
            return "–" if x is None else f"{x:.3f}"

        lines += ["## Judge against simulator truth", "",
                  f"precision {f(conf['precision'])}, recall {f(conf['recall'])}, accuracy "
                  f"{f(conf['accuracy'])} over {conf['n']} judged rollouts (tp {conf['tp']}, "
                  f"fp {conf['fp']}, fn {conf['fn']}, tn {conf['tn']}); unjudged rollouts are not "
                  "counted.", ""]
    if report["planner_scores"]["n"] or report["detector_scores"]["tp"] + report["detector_scores"]["fn"]:
        ps, ds = report["planner_scores"], report["detector_scores"]

        def g(x: float | None) -> str:
            return "–" if x is None else f"{x:.3f}"

        lines += ["## Against simulator truth: planner, detector, scene estimate", "",
                  f"- planner: first task correct in {ps['correct']}/{ps['n']} ({g(ps['rate'])}, 95 % CI "
                  f"{ps['ci95'][0]:.3f}–{ps['ci95'][1]:.3f})",
                  f"- intervention detector: recall {g(ds['recall'])} (tp {ds['tp']}, fn {ds['fn']}), false "
                  f"alarms {g(ds['false_alarm_rate'])} (fp {ds['fp']} of {ds['fp'] + ds['tn']})", ""]
        est = report["estimate"]
        if any(v["n"] for v in est.values()):
            lines += ["| estimate predicate | accuracy | n |", "|---|---|---|"]
            lines += [f"| {p} | {g(v['accuracy'])} | {v['n']} |" for p, v in est.items()]
            lines.append("")
    for title, key in (("Interventions by cause (detected)", "interventions_by_cause"),
                       ("Interventions by cause (truth)", "interventions_truth_by_cause")):
        if report[key]:
            lines += [f"{title}:", ""] + [f"- {c}: {k}" for c, k in report[key].items()] + [""]
    lines += ["## Time per attempt (s, mean)", "", "| stage | s |", "|---|---|"]
    lines += [f"| {k} | {v:.2f} |" for k, v in report["seconds_per_attempt"].items()]
    lines += ["", "## Source demos (UCB)", "", "| task | arm | rewards in window | mean | UCB |",
              "|---|---|---|---|---|"]
    for b in sorted(report["bandit"], key=lambda b: (b["task"], -(b["mean"] or 0))):
        lines.append(f"| {b['task']} | {b['arm']} | {b['pulls_in_window']} | {b['mean']:.2f} | "
                     f"{b['ucb']:.2f} |")
    learned = report["downstream"]
    if learned:
        lines += ["", "## Downstream Diffusion Policy, retrained as play went on", "",
                  "| task | after attempts | training episodes | success | trials |", "|---|---|---|---|---|"]
        lines += [f"| {r['task']} | {r['attempts']} | {r.get('train_episodes', '–')} | "
                  f"{r.get('success_rate', 0):.2f} | {r.get('trials', '–')} |" for r in learned]
    lines += ["", "![cumulative successes](cumulative.png)", ""]
    if report["position_spread_m"]:
        lines += ["![object positions](heatmaps.png)", ""]
    (rep_dir / "report.md").write_text("\n".join(lines))
    return report
