"""Scale-out on Ray: play attempts per hour, policy-table and ``make run`` wall time, 1 vs N workers.

    python benchmarks/scale.py --out runs/bench/scale [--workers 1,2] [--parts play,table,make-run]
        [--attempts 40] [--trials 10] [--results benchmarks/results/scale]

* ``play``: play with its defaults (``PlayConfig``: today the vision planner, judge and detector
  with the default matcher, dense where torch is installed; ``--stack privileged`` for the
  simulator's stand-ins), the default scene and 10 demos per task, for ``--attempts`` attempts
  from a fresh run folder, once per worker count (1 is the sequential loop in this process, no
  Ray). Rates: attempts over
  the run's own clock (from the driver's start to its last commit, the play report's
  definition), and end to end (Ray start and world building included).
* ``table``: a policy table of tether + sift with 10 demos on the six play tasks, ``--trials``
  seeded trials per cell (demos recorded beforehand, not timed); the same table either way.
* ``make-run``: what ``make run`` runs (``tether quickstart --num 10`` then 30 attempts of
  ``tether play``), in a fresh folder, timed as subprocesses.

CPU time is measured per process (getrusage, ffmpeg children included) and, for the workers,
asked of each worker; a 16-core projection is derived from CPU seconds per attempt. The CPU time
that processes outside this run's session take during each part is recorded, and so is the steal
time of a virtual machine (CPU time its host gave to other guests; the load average before and
after, for reference): a part where either took over 5 % of the cores says it was busy.
Each part's result is written as soon as it is done and skipped on a rerun (``--force`` redoes).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from tether.cluster import ForeignLoad, cpu_seconds
from tether.play.config import PlayConfig
from tether.sim.demos import ensure_demos, ensure_demos_of
from tether.sim.evaluation import EvalResult, evaluate_cells, evaluate_policy, make_cell
from tether.sim.play import sim_play_loop
from tether.sim.tasks import TASK_NAMES
from tether.sim.workers import SimWorkers, sim_workers


def machine() -> dict[str, Any]:
    return {"cpus": os.cpu_count(), "load_1_5_15": list(os.getloadavg())}


BUSY_SHARE = 0.05  # of the cores' time: more than this taken by others marks a part busy


def busy_note(foreign_cpu_s: float | None, wall_s: float, cpus: int,
              steal_s: float | None = None) -> str | None:
    """A warning when processes outside this run's session, or the virtual machine's host (steal
    time: other guests on the same cores), took more than 5 % of the cores.

    Not the load average: it counts the run's own threads (three or more on two cores while two
    worlds play) and lags by a minute, so right after a part it reads "busy" on an idle machine.
    """
    if foreign_cpu_s is None:
        return "other processes' CPU time unknown (no /proc); timings may include other work"
    cores_s = max(wall_s * cpus, 1e-9)
    notes = []
    if foreign_cpu_s / cores_s > BUSY_SHARE:
        notes.append(f"other processes took {foreign_cpu_s:.0f} CPU-s ({100 * foreign_cpu_s / cores_s:.0f} % "
                     f"of {cpus} cores)")
    if steal_s is not None and steal_s / cores_s > BUSY_SHARE:
        notes.append(f"the host gave {steal_s:.0f} CPU-s ({100 * steal_s / cores_s:.0f} % of {cpus} cores) "
                     "to other virtual machines (steal time)")
    if notes:
        return (f"machine busy: {'; '.join(notes)} during this part; timings are not an idle-machine "
                "measurement")
    return None


def record_demos_for(root: Path, pool: SimWorkers | None, num: int) -> None:
    seeds = [(t, 1000 * 0 + 100 * i) for i, t in enumerate(TASK_NAMES)]  # record_play_demos' seeds
    if pool is not None:
        ensure_demos_of(seeds, num, root, workers=pool)
    else:
        for task, seed in seeds:
            ensure_demos(task, num, seed, root)


STACKS = {"default": {}, "privileged": {"planner": "symbolic", "fallback_planner": "symbolic",
                                        "evaluator": "sim", "detector": "sim"}}


def part_play(out: Path, demos: Path, workers: int, attempts: int, num: int,
              stack: dict[str, Any]) -> dict[str, Any]:
    run = out / f"play_w{workers}"
    shutil.rmtree(run, ignore_errors=True)
    cfg = PlayConfig(out=run, attempts=attempts, seed=0, demos=demos, demos_per_task=num, **stack)
    cpu0, t0 = cpu_seconds(), time.perf_counter()
    loop = sim_play_loop(cfg, workers=workers)
    t_ready = time.perf_counter()
    pool = getattr(loop, "pool", None)
    w0 = pool.call_all("usage") if pool is not None else []
    cpu_ready = cpu_seconds()
    try:
        stats = loop.run()
        w1 = pool.call_all("usage") if pool is not None else []
    finally:
        loop.close()
        if pool is None:
            loop.world.close()
    t1, cpu1 = time.perf_counter(), cpu_seconds()
    s = stats.summary()
    driver_cpu = cpu1 - cpu_ready
    worker_cpu = sum(b - a for a, b in zip(w0, w1, strict=True))
    return {
        "workers": workers, "attempts": s["attempts"], "successes": s["successes"],
        "true_successes": s["true_successes"], "interventions": s["interventions"],
        "attempts_per_hour": s["attempts_per_hour"],  # over the run's clock (the report's)
        "attempts_per_hour_from_ready": s["attempts"] / ((t1 - t_ready) / 3600),
        "attempts_per_hour_end_to_end": s["attempts"] / ((t1 - t0) / 3600),
        "run_wall_s": s["wall_s"], "startup_s": t_ready - t0, "end_to_end_s": t1 - t0,
        "startup_cpu_s": cpu_ready - cpu0,
        "driver_cpu_s_per_attempt": driver_cpu / max(s["attempts"], 1),
        "worker_cpu_s_per_attempt": worker_cpu / max(s["attempts"], 1),
        "seconds_per_attempt_by_stage": s["seconds_per_attempt"],
        "components": loop.components, "play_config": cfg.to_json(),
    }


def part_table(out: Path, demos: Path, workers: int, trials: int, num: int) -> dict[str, Any]:
    pool = sim_workers(workers)
    cpu0, t0 = cpu_seconds(), time.perf_counter()
    w0 = pool.pool.call_all("usage") if pool is not None else []
    t_ready = time.perf_counter()  # Ray started and every worker up (their imports done)
    cells = []

    def done(task: str, res: EvalResult) -> None:
        cells.append({"task": task, "successes": res.successes, "trials": res.trials,
                      "results": [(r.trial, r.success, r.source, r.reason) for r in res.results]})
        print(f"  table w{workers} {task}: {res.successes}/{res.trials}", flush=True)

    try:
        if pool is None:  # the sequential table: one cell after another
            for task in TASK_NAMES:
                done(task, evaluate_policy(task, demos, trials=trials, seed=0, correspondence="sift",
                                           num_demos=num))
        else:  # every cell at once, a worker keeping to its cell (policy_table.py --workers)
            specs = [make_cell(t, demos, correspondence="sift", num_demos=num) for t in TASK_NAMES]
            evaluate_cells(specs, pool, trials=trials, seed=0,
                           done=lambda j, res, _span: done(TASK_NAMES[j], res))
            cells.sort(key=lambda c: TASK_NAMES.index(c["task"]))
        w1 = pool.pool.call_all("usage") if pool is not None else []
    finally:
        if pool is not None:
            pool.close()
    t1, cpu1 = time.perf_counter(), cpu_seconds()
    n = trials * len(TASK_NAMES)
    return {"workers": workers, "cells": cells, "wall_s": t1 - t0, "wall_from_ready_s": t1 - t_ready,
            "trials": n,
            "driver_cpu_s_per_trial": (cpu1 - cpu0) / n,
            "worker_cpu_s_per_trial": sum(b - a for a, b in zip(w0, w1, strict=True)) / n}


def part_make_run(out: Path, workers: int, num: int, attempts: int) -> dict[str, Any]:
    run = out / f"make_run_w{workers}"
    shutil.rmtree(run, ignore_errors=True)
    cli = [sys.executable, "-m", "tether.cli"]
    steps = {
        "quickstart": [*cli, "quickstart", "--out", str(run), "--num", str(num), "--workers", str(workers)],
        "play": [*cli, "play", "--out", str(run / "play"), "--demos", str(run / "demos"), "--attempts",
                 str(attempts), "--workers", str(workers)],
    }
    times = {}
    for name, cmd in steps.items():
        t0 = time.perf_counter()
        with open(out / f"make_run_w{workers}_{name}.log", "w") as log:
            subprocess.run(cmd, check=True, stdout=log, stderr=subprocess.STDOUT)
        times[name] = time.perf_counter() - t0
    summary = (run / "summary.md").read_text().splitlines()[2]
    return {"workers": workers, "wall_s": sum(times.values()), "steps_s": times, "quickstart": summary}


def projection(play: dict[str, dict[str, Any]], cores: int = 16) -> dict[str, Any]:
    """Attempts per hour on ``cores`` cores from CPU seconds per attempt (a projection, not a run)."""
    seq = play.get("1")
    par = next((play[k] for k in sorted(play, key=int) if int(k) > 1), None)
    if seq is None or par is None:
        return {}
    total = par["driver_cpu_s_per_attempt"] + par["worker_cpu_s_per_attempt"]
    driver = par["driver_cpu_s_per_attempt"]
    cpu_bound = 3600 * cores / total  # every core busy with attempts and commits
    driver_bound = 3600 / driver if driver > 0 else float("inf")  # one driver commits them all
    return {
        "cores": cores,
        "cpu_s_per_attempt_sequential": seq["driver_cpu_s_per_attempt"],
        "cpu_s_per_attempt_with_workers": total,
        "driver_cpu_s_per_attempt": driver,
        "cpu_bound_attempts_per_hour": cpu_bound,
        "driver_bound_attempts_per_hour": driver_bound,
        "projected_attempts_per_hour": min(cpu_bound, driver_bound),
        "bound": "cpu" if cpu_bound <= driver_bound else "driver",
        "note": ("projection from measured CPU seconds per attempt, assuming every core runs a "
                 "worker or the driver at the measured cost, no memory or rendering contention "
                 "and a driver on one core; not a measurement"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("runs/bench/scale"))
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--parts", default="play,table,make-run")
    ap.add_argument("--attempts", type=int, default=40)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--results", type=Path, default=Path("benchmarks/results/scale"))
    ap.add_argument("--force", action="store_true", help="redo parts already measured")
    ap.add_argument("--stack", choices=tuple(STACKS), default="default",
                    help="play components: PlayConfig's defaults, or the simulator's privileged ones")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke test: 2 demos per task, 4 attempts, 2 trials, make run with 2 demos and "
                    "4 attempts (results under runs/, not benchmarks/)")
    args = ap.parse_args()
    num, make_attempts = 10, 30  # what make run uses
    if args.quick:
        num, make_attempts, args.attempts, args.trials = 2, 4, 4, 2
        if args.results == Path("benchmarks/results/scale"):
            args.results = args.out / "results"
    counts = [int(x) for x in args.workers.split(",")]
    parts = args.parts.split(",")
    args.out.mkdir(parents=True, exist_ok=True)
    args.results.mkdir(parents=True, exist_ok=True)
    path = args.results / "scale.json"
    res: dict[str, Any] = json.loads(path.read_text()) if path.exists() and not args.force else {}
    res["settings"] = {"attempts": args.attempts, "trials": args.trials, "demos_per_task": num,
                       "stack": args.stack,
                       "make_run": {"num": num, "attempts": make_attempts}, "quick": args.quick}
    demos = args.out / "demos"
    if {"play", "table"} & set(parts):
        pool = sim_workers(max(counts))
        try:
            record_demos_for(demos, pool, num)  # not timed
        finally:
            if pool is not None:
                pool.close()
    for part in parts:
        for n in counts:
            key = str(n)
            if res.get(part, {}).get(key, {}).get("settings") == res["settings"]:
                print(f"{part} with {n} workers: done before with these settings, skipped", flush=True)
                continue
            print(f"{part} with {n} workers ...", flush=True)
            before, others, t_part = machine(), ForeignLoad(), time.perf_counter()
            if part == "play":
                r = part_play(args.out, demos, n, args.attempts, num, STACKS[args.stack])
            elif part == "table":
                r = part_table(args.out, demos, n, args.trials, num)
            elif part == "make-run":
                r = part_make_run(args.out, n, num, make_attempts)
            else:
                raise SystemExit(f"unknown part {part!r}; parts are play, table, make-run")
            after, wall = machine(), time.perf_counter() - t_part
            foreign, steal = others.cpu_s(), others.steal_s()
            r.update(machine_before=before, machine_after=after, other_processes_cpu_s=foreign,
                     steal_cpu_s=steal, part_wall_s=wall,
                     busy=busy_note(foreign, wall, before["cpus"] or 1, steal), settings=res["settings"])
            res.setdefault(part, {})[key] = r
            res["projection_16_cores"] = projection(res.get("play", {}))
            path.write_text(json.dumps(res, indent=2, default=float))
            if r["busy"]:
                print(f"  warning: {r['busy']}", flush=True)
    shown = sorted(set(counts))  # fewest workers first whatever order they ran in: speed-up = most / fewest
    print("\n| measurement | " + " | ".join(f"{n} worker{'s' * (n > 1)}" for n in shown) + " | speed-up |")
    print("|---" * (len(shown) + 2) + "|")

    def row(label: str, part: str, field: str, higher: bool) -> None:
        vals = [res.get(part, {}).get(str(n), {}).get(field) for n in shown]
        if any(v is None for v in vals):
            return
        speed = vals[-1] / vals[0] if higher else vals[0] / vals[-1]
        cells = " | ".join(f"{v:.0f}" if v > 20 else f"{v:.2f}" for v in vals)
        print(f"| {label} | {cells} | {speed:.2f}× |")

    row("play attempts per hour (run clock)", "play", "attempts_per_hour", True)
    row("play attempts per hour (end to end)", "play", "attempts_per_hour_end_to_end", True)
    row("policy table wall time (s)", "table", "wall_s", False)
    row("make run wall time (s)", "make-run", "wall_s", False)
    proj = res.get("projection_16_cores")
    if proj:
        print(f"\nProjection (not a measurement) for {proj['cores']} cores: "
              f"{proj['projected_attempts_per_hour']:.0f} attempts/h ({proj['bound']}-bound; "
              f"{proj['cpu_s_per_attempt_with_workers']:.2f} CPU s per attempt, of which the driver "
              f"{proj['driver_cpu_s_per_attempt']:.2f})")
    notes = {f"{p} w{n}": r["busy"] for p in parts for n, r in res.get(p, {}).items() if r.get("busy")}
    for k, v in notes.items():
        print(f"warning ({k}): {v}")
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
