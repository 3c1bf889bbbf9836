"""``tether eval``'s trials with every trial's record and the process CPU time of each decision.

    python benchmarks/eval_decision_cpu.py --task pineapple-table-bowl --demos DIR --out eval.json
        [--trials 10] [--seed 0] [--correspondence sift]

The same :func:`~tether.sim.evaluation.evaluate_policy` call as ``tether eval --json`` (which
prints only the summary), plus the CPU seconds of each ``plan`` call, which a busy machine
inflates less than the wall time. Clear the dataset's ``.tether-cache/features`` first to measure
demos never seen before.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

from tether.policies.tether import TetherPolicy
from tether.sim.evaluation import evaluate_policy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", required=True)
    ap.add_argument("--demos", type=Path, required=True)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--correspondence", default="sift")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    cpu: list[float] = []
    plan = TetherPolicy.plan

    def timed(self: TetherPolicy, *a: Any, **k: Any) -> Any:
        c = time.process_time()
        try:
            return plan(self, *a, **k)
        finally:
            cpu.append(time.process_time() - c)

    TetherPolicy.plan = timed  # type: ignore[method-assign]
    load_start = os.getloadavg()
    res = evaluate_policy(args.task, args.demos, trials=args.trials, seed=args.seed,
                          correspondence=args.correspondence)
    out = {**res.to_dict(), "decision_cpu_s": cpu, "load_average_start": list(load_start),
           "load_average_end": list(os.getloadavg())}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(f"{args.task}: {res.successes}/{res.trials} successes, mean decision {res.mean_decision_s:.3f} s, "
          f"mean decision CPU {sum(cpu) / max(1, len(cpu)):.3f} s; wrote {args.out}")


if __name__ == "__main__":
    main()
