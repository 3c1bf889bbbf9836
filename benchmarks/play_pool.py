"""Pool several play runs' raw attempt logs: one table with each run and all of them together.

    python benchmarks/play_pool.py vision_s0=benchmarks/results/play_v11/vision_s0/play_log.jsonl.gz \
        vision_s1=.../play_log.jsonl.gz [--pool vision_s0,vision_s1] [--out pooled.json]

Each argument is ``NAME=PATH`` to a run's ``play_log.jsonl`` (gzipped or not; read only, never
truncated). ``--pool`` names the runs whose attempts are pooled (default: all); a pooled rate is
the pooled attempts over the pooled wall-clock (each run timed start to end), and every interval is
a 95 % Wilson interval over the pooled attempts. Everything comes from the logs, so anyone can
recompute it from the committed files.
"""

from __future__ import annotations

import argparse
import gzip
import json
from pathlib import Path
from typing import Any

from tether.play.record import AttemptRecord, PlayLogError, parse_log
from tether.play.report import build_report


def read_records(path: Path) -> list[AttemptRecord]:
    """Every committed attempt of a log; unlike ``read_log`` a torn last line is an error here
    (a committed result file should have none) and the file is never changed."""
    data = path.read_bytes()
    if path.suffix == ".gz":
        data = gzip.decompress(data)
    try:
        records, good = parse_log(data, path)
    except PlayLogError as e:
        raise SystemExit(str(e)) from None
    if good < len(data):
        raise SystemExit(f"{path}: line {len(records) + 1} is torn (not JSON or no newline)")
    if not records:
        raise SystemExit(f"{path}: no attempts")
    return records


def summarise(records: list[AttemptRecord]) -> dict[str, Any]:
    """The headline numbers of one set of attempts, each with its 95 % interval."""
    r = build_report(records)
    ps, ds, cf = r["planner_scores"], r["detector_scores"], r["confusion"]
    return {
        "attempts": r["attempts"],
        "true_successes": r["true_successes"], "true_success_ci95": r.get("true_success_ci95"),
        "judged_successes": r["successes"], "judged_success_ci95": r["success_ci95"],
        "interventions_truth_events": r.get("intervention_events_truth"),
        "interventions_truth_ci95": r.get("intervention_events_truth_ci95"),
        "interventions_detected": r["interventions"], "interventions_detected_ci95": r["interventions_ci95"],
        "detector": {k: ds[k] for k in ("tp", "fn", "fp", "tn", "recall", "false_alarm_rate")},
        "planner_correct": ps["correct"], "planner_n": ps["n"], "planner_ci95": ps["ci95"],
        "judge_precision": cf["precision"], "judge_recall": cf["recall"], "judge_n": cf["n"],
        "estimate_accuracy": {p: v["accuracy"] for p, v in r["estimate"].items()},
        "wall_s": r["wall_s"], "attempts_per_hour": r["attempts_per_hour"],
        "per_task": r["per_task"], "components": r["components"],
        "privileged_attempts": r["privileged_attempts"],
    }


def _ci(k: int | None, n: int, ci: list[float] | tuple[float, float] | None) -> str:
    if k is None or ci is None:
        return "–"
    return f"{k}/{n} = {k / n:.1%} [{ci[0]:.1%}, {ci[1]:.1%}]"


def table(rows: dict[str, dict[str, Any]]) -> str:
    names = list(rows)
    lines = ["| | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]

    def line(label: str, f: Any) -> None:
        lines.append(f"| {label} | " + " | ".join(f(rows[n]) for n in names) + " |")

    def g(x: float | None) -> str:
        return "–" if x is None else f"{x:.3f}"

    line("attempts", lambda s: str(s["attempts"]))
    line("privileged attempts", lambda s: str(s["privileged_attempts"]))
    line("true successes", lambda s: _ci(s["true_successes"], s["attempts"], s["true_success_ci95"]))
    line("judged successes", lambda s: _ci(s["judged_successes"], s["attempts"], s["judged_success_ci95"]))
    line("interventions needed (truth, events)",
         lambda s: _ci(s["interventions_truth_events"], s["attempts"], s["interventions_truth_ci95"]))
    line("interventions detected",
         lambda s: _ci(s["interventions_detected"], s["attempts"], s["interventions_detected_ci95"]))
    line("detector recall / false-alarm rate",
         lambda s: f"{g(s['detector']['recall'])} / {g(s['detector']['false_alarm_rate'])}")
    line("planner correct", lambda s: _ci(s["planner_correct"], s["planner_n"], s["planner_ci95"]))
    line("judge precision / recall", lambda s: f"{g(s['judge_precision'])} / {g(s['judge_recall'])}")
    line("attempts per wall-clock hour",
         lambda s: f"{s['attempts_per_hour']:.0f} ({s['wall_s'] / 3600:.2f} h)")
    tasks = sorted({t for s in rows.values() for t in s["per_task"]})
    for t in tasks:
        line(f"{t} (attempts / true successes)",
             lambda s, t=t: (f"{s['per_task'][t]['attempts']} / {s['per_task'][t]['true_successes']}"
                             if t in s["per_task"] else "–"))
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", help="NAME=PATH to a play_log.jsonl[.gz]")
    ap.add_argument("--pool", default=None, help="comma-separated names to pool (default: all)")
    ap.add_argument("--out", type=Path, default=None, help="write the table's numbers as JSON here")
    args = ap.parse_args()
    logs: dict[str, list[AttemptRecord]] = {}
    for spec in args.runs:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            raise SystemExit(f"expected NAME=PATH, got {spec!r}")
        logs[name] = read_records(Path(path))
    pool = args.pool.split(",") if args.pool else list(logs)
    unknown = [n for n in pool if n not in logs]
    if unknown:
        raise SystemExit(f"--pool names runs not given: {', '.join(unknown)}")
    rows = {n: summarise(r) for n, r in logs.items()}
    if len(pool) > 1:
        rows["pooled (" + " + ".join(pool) + ")"] = summarise([r for n in pool for r in logs[n]])
    print(table(rows))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"runs": {n: str(p) for n, p in (s.split("=", 1) for s in args.runs)},
                                        "pooled": pool, "rows": rows}, indent=2, default=float) + "\n")
        print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
