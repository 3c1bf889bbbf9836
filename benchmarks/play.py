"""Autonomous play in simulation: success with a 95 % interval, attempts per hour, interventions.

    python benchmarks/play.py --out runs/bench/play_s0 --attempts 500 --seed 0 [--demos DIR]
        [--stack vision|privileged] [--results benchmarks/results/play_x]
        [--workers N [--address auto|ray://HOST:10001]]

``--stack vision`` (the default) is the non-privileged stack: vision planner, judge and detector,
the default matcher's correspondences (``dense`` where torch is installed, else ``sift``;
``--correspondence`` picks another), noisy cameras; ``--stack privileged`` is the simulator's stand-ins
(symbolic planner, sim judge, sim detector). ``--planner/--evaluator/--detector`` override.

Resumable: rerunning with the same --out continues the same run (its settings must match).
What play counts as a success is the judge's verdict; the simulator's predicates score every
attempt beside it. Attempts per hour are over the run's wall-clock from start to end. Prints a
table and writes ``play_benchmark.json``; with ``--results``, copies the report, its pictures
and the gzipped raw attempt log there, so every figure can be recomputed.
"""

from __future__ import annotations

import argparse
import gzip
import json
import shutil
import time
from pathlib import Path

from tether.play.config import PlayConfig
from tether.play.loop import PlayLoop
from tether.play.record import LOG_NAME
from tether.play.report import write_report
from tether.sim.play import sim_play_loop

STACKS = {
    "vision": dict(planner="vision", fallback_planner="vision", evaluator="vision", detector="vision"),
    "privileged": dict(planner="symbolic", fallback_planner="symbolic", evaluator="sim", detector="sim"),
}


def main() -> None:
    d = PlayConfig(out=Path("runs/bench/play"))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=d.out)
    ap.add_argument("--attempts", type=int, default=500)
    ap.add_argument("--demos", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--correspondence", default=d.correspondence)
    ap.add_argument("--stack", choices=("vision", "privileged"), default="vision")
    ap.add_argument("--planner", default=None)
    ap.add_argument("--fallback-planner", default=None)
    ap.add_argument("--evaluator", default=None)
    ap.add_argument("--detector", default=None)
    ap.add_argument("--results", type=Path, default=None, help="copy report + raw log here")
    ap.add_argument("--spread-dropoffs", action="store_true",
                    help="set objects down on the table/shelf at spots spread over the demos' spots")
    ap.add_argument("--workers", type=int, default=1, help="worlds at once on Ray (1: this process)")
    ap.add_argument("--address", default=None, help="Ray cluster: auto or ray://HOST:10001")
    args = ap.parse_args()
    stack = STACKS[args.stack]
    fallback = args.fallback_planner or stack["fallback_planner"]
    cfg = PlayConfig(out=args.out, attempts=args.attempts, seed=args.seed, demos=args.demos,
                     correspondence=args.correspondence, planner=args.planner or stack["planner"],
                     fallback_planner=None if fallback == "none" else fallback,
                     evaluator=args.evaluator or stack["evaluator"],
                     detector=args.detector or stack["detector"], spread_dropoffs=args.spread_dropoffs)
    t0 = time.perf_counter()

    def show(r, s) -> None:
        true = "" if r.truth is None else f" truth={'ok' if r.truth.success else 'no'}"
        print(f"{s.attempts:4d} {r.task or '-':24s} {'ok ' if r.success else 'no '}{true} "
              f"{s.success_rate:.2f} {s.attempts_per_hour:.0f}/h {r.intervention or ''}", flush=True)

    loop = sim_play_loop(cfg, on_attempt=show, log=lambda m: print(m, flush=True), workers=args.workers,
                         address=args.address)
    try:
        loop.run()
    finally:
        loop.close()
        if isinstance(loop, PlayLoop):
            loop.world.close()
    rep = write_report(args.out)
    n = rep["attempts"]
    lo, hi = rep["success_ci95"]
    print("\n| metric | value |\n|---|---|")
    print(f"| components | {json.dumps(rep['components'])} |")
    print(f"| attempts | {n} |")
    print(f"| judged success rate | {rep['success_rate']:.3f} (95 % CI {lo:.3f}–{hi:.3f}) |")
    if rep.get("true_success_rate") is not None:
        tlo, thi = rep["true_success_ci95"]
        print(f"| true success rate | {rep['true_success_rate']:.3f} (95 % CI {tlo:.3f}–{thi:.3f}) |")
    print(f"| attempts per wall-clock hour | {rep['attempts_per_hour']:.0f} |")
    print(f"| interventions (detected) | {rep['interventions']} ({rep['interventions'] / max(n, 1):.2%}) |")
    if rep.get("interventions_truth") is not None:
        print(f"| interventions (truth) | {rep['interventions_truth']} "
              f"({rep['interventions_truth'] / max(n, 1):.2%}) |")
    if rep.get("intervention_events_truth") is not None:
        print(f"| intervention events (truth) | {rep['intervention_events_truth']} "
              f"({rep['intervention_events_truth'] / max(n, 1):.2%}) |")
    for cause, k in rep["interventions_by_cause"].items():
        print(f"| intervention: {cause} | {k} |")
    ds, ps, cf = rep["detector_scores"], rep["planner_scores"], rep["confusion"]
    print(f"| detector recall / false alarms (vs truth) | {ds['recall']} / {ds['false_alarm_rate']} |")
    print(f"| planner correct (vs truth) | {ps['rate']} ({ps['correct']}/{ps['n']}) |")
    print(f"| judge precision / recall (vs truth) | {cf['precision']} / {cf['recall']} (n {cf['n']}) |")
    for p, v in rep["estimate"].items():
        print(f"| estimate accuracy: {p} | {v['accuracy']} (n {v['n']}) |")
    for stage, s in rep["seconds_per_attempt"].items():
        print(f"| s per attempt: {stage} | {s:.2f} |")
    path = args.out / "play_benchmark.json"
    session = time.perf_counter() - t0
    path.write_text(json.dumps({**rep, "settings": cfg.to_json(), "workers": args.workers,
                                "wall_s_this_session": session},
                               indent=2, default=float))
    print(f"\nwrote {path}")
    if args.results is not None:
        args.results.mkdir(parents=True, exist_ok=True)
        for f in (args.out / "report").iterdir():
            shutil.copy2(f, args.results / f.name)
        shutil.copy2(path, args.results / path.name)
        with open(args.out / LOG_NAME, "rb") as src, gzip.open(args.results / f"{LOG_NAME}.gz", "wb") as dst:
            shutil.copyfileobj(src, dst)
        print(f"copied the report and the raw log to {args.results}")


if __name__ == "__main__":
    main()
