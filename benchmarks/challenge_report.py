"""The challenge tasks' table (issue 15) from the JSON the benchmarks wrote, with Wilson intervals.

    python benchmarks/challenge_report.py --tables runs/challenge2/oracle runs/challenge2/sift \
        [--experts runs/challenge2/experts_trials] [--out benchmarks/results/challenge/table.md]

Reads ``policy_table.json`` under each ``--tables`` folder (``benchmarks/policy_table.py``) and
``sim_speed.json`` under ``--experts`` (``benchmarks/sim_speed.py --scenes challenge``) and prints
one markdown row per (policy, correspondence, demos) with k/n and the 95 % Wilson interval per
task; a cell not measured reads "not run". Nothing is computed here but the intervals.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tether.play.stats import wilson
from tether.sim.challenge import CHALLENGE_TASK_NAMES

PAPER_10 = {"wipe-board": 0.6, "open-cabinet": 0.6, "hang-tape": 0.7, "insert-pod": 0.4}


def cell(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k}/{n} = {k / n:.2f} [{lo:.2f}, {hi:.2f}]"


def rows_of(tables: list[Path]) -> dict[tuple[str, str, int], dict[str, dict]]:
    out: dict[tuple[str, str, int], dict[str, dict]] = {}
    for folder in tables:
        for e in json.loads((folder / "policy_table.json").read_text())["rows"]:
            if e["task"] not in CHALLENGE_TASK_NAMES:
                continue
            xv = " (+cross-view oracle)" if e.get("cross_view") == "oracle" else ""
            out.setdefault((e["policy"], e["correspondence"] + xv, e["num_demos"]), {})[e["task"]] = e
    return out


def table(tables: list[Path], experts: Path | None) -> str:
    head = "| policy | correspondence | demos | " + " | ".join(CHALLENGE_TASK_NAMES) + " |"
    lines = [head, "|---" * (3 + len(CHALLENGE_TASK_NAMES)) + "|",
             "| paper (real robot, 10 trials) | semantic | 10 | "
             + " | ".join(f"{PAPER_10[t]:.1f}" for t in CHALLENGE_TASK_NAMES) + " |"]
    if experts is not None:
        ex = json.loads((experts / "sim_speed.json").read_text())["expert"]
        lines.append("| scripted expert | – | – | " + " | ".join(
            cell(ex[t]["successes"], ex[t]["trials"]) if t in ex else "not run"
            for t in CHALLENGE_TASK_NAMES) + " |")
    for (policy, corr, k), by_task in sorted(rows_of(tables).items(), key=lambda r: (r[0][1], -r[0][2])):
        cells = [cell(by_task[t]["successes"], by_task[t]["trials"]) if t in by_task else "not run"
                 for t in CHALLENGE_TASK_NAMES]
        lines.append(f"| {policy} | {corr} | {k} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tables", type=Path, nargs="+", required=True)
    ap.add_argument("--experts", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    text = table(args.tables, args.experts)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
        print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
