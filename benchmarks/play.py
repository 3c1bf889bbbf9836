"""Autonomous play in simulation: success rate, attempts per hour, interventions, scene spread.

    python benchmarks/play.py --out runs/bench/play [--attempts 500] [--demos DIR] [--seed 0]

Resumable: rerunning with the same --out continues the same play session. Success is the
evaluator's verdict (the simulator's predicates by default); prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from tether.play.loop import PlayConfig, PlayLoop
from tether.play.report import write_report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("runs/bench/play"))
    ap.add_argument("--attempts", type=int, default=500)
    ap.add_argument("--demos", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--correspondence", default="sift")
    args = ap.parse_args()
    t0 = time.perf_counter()
    loop = PlayLoop(PlayConfig(out=args.out, attempts=args.attempts, seed=args.seed, demos=args.demos,
                               correspondence=args.correspondence),
                    on_attempt=lambda r, s: print(
                        f"{s.attempts:4d} {r.get('task') or '-':24s} "
                        f"{'ok ' if r.get('verdict') else 'no '} {s.success_rate:.2f} "
                        f"{s.attempts_per_hour:.0f}/h {r.get('intervention') or ''}", flush=True),
                    log=lambda m: print(m, flush=True))
    try:
        stats = loop.run()
    finally:
        loop.close()
    rep = write_report(args.out)
    s = stats.summary()
    print("\n| metric | value |\n|---|---|")
    print(f"| attempts | {s['attempts']} |")
    print(f"| success rate | {s['success_rate']:.3f} |")
    print(f"| attempts per wall-clock hour | {s['attempts_per_hour']:.0f} |")
    print(f"| interventions | {s['interventions']} ({s['interventions'] / max(s['attempts'], 1):.2%}) |")
    for cause, n in s["interventions_by_cause"].items():
        print(f"| intervention: {cause} | {n} |")
    for k, v in rep["position_spread_m"].items():
        print(f"| position spread {k} (m) | {v:.3f} |")
    path = args.out / "play_benchmark.json"
    path.write_text(json.dumps({**s, "position_spread_m": rep["position_spread_m"],
                                "wall_s_this_run": time.perf_counter() - t0}, indent=2, default=float))
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
