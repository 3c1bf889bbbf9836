"""The paper's policy table, in simulation.

    python benchmarks/policy_table.py --out runs/bench [--trials 20] [--backends oracle,sift]
        [--num-demos 10,5,1] [--columns all|play|variants|challenge|TASK[:VARIANT],...] [--demos DIR]
        [--resume] [--workers N [--address auto|ray://HOST:10001]]

Rows: tether with 10, 5 and 1 demos per correspondence backend, replay, pose-oracle. Columns: the
six play tasks, pineapple-table-bowl with the apple, strawberry, basket and cup variants, and
(``challenge``) the paper's four challenging tasks, each in its own scene (wipe-board,
open-cabinet, hang-tape, insert-pod; their demos go to ``DEMOS/challenge/<task>``, a dataset per
world). Demos (10 per task, scripted expert) are recorded into ``--demos`` when missing. Success
comes from the simulator's predicates only. Prints a markdown table and writes JSON with every
trial, a 95 % (Wilson) interval per cell, plus decision latency split into matching,
triangulation and warping. ``--resume`` keeps the cells already in the JSON (also those of other
rows and columns than this run's, so cells may be added run by run). With ``--workers N``
the trials of each cell (and the missing demos) are spread over N Ray workers with the same seeds:
the table is the sequential one; only the decision times differ.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np

from tether.play.stats import wilson
from tether.sim.challenge import CHALLENGE_TASK_NAMES, is_challenge
from tether.sim.demos import ensure_demos, ensure_demos_of
from tether.sim.evaluation import (
    EvalResult,
    evaluate_cells,
    evaluate_policy,
    latency_split,
    make_cell,
)
from tether.sim.tasks import TASK_NAMES, get_task
from tether.sim.workers import SimWorkers, sim_workers

VARIANT_COLUMNS = [("pineapple-table-bowl", v) for v in ("apple", "strawberry", "basket", "cup")]
CHALLENGE_COLUMNS: list[tuple[str, str | None]] = [(t, None) for t in CHALLENGE_TASK_NAMES]
GROUPS = ("all", "play", "variants", "challenge")


def columns(spec: str) -> list[tuple[str, str | None]]:
    play = [(t, None) for t in TASK_NAMES]
    if spec == "all":
        return play + VARIANT_COLUMNS
    if spec == "play":
        return play
    if spec == "variants":
        return VARIANT_COLUMNS
    if spec == "challenge":
        return CHALLENGE_COLUMNS
    out = []
    for item in spec.split(","):
        if item in GROUPS:  # groups may be combined: play,variants
            out += columns(item)
            continue
        task, _, variant = item.partition(":")
        get_task(task)  # an unknown name fails here, before any demo is recorded
        out.append((task, variant or None))
    return out


def demos_for(root: Path, task: str) -> Path:
    """A challenge task's demos live in their own dataset: its world is another scene."""
    return root / "challenge" / task if is_challenge(task) else root



def commit() -> str:
    """The code's git commit (``+dirty``: uncommitted changes to the code), so each cell says what ran."""
    here = Path(__file__).parent
    code = ["--", ":(top)src", ":(top)benchmarks/*.py"]

    def git(*a: str) -> str:
        out = subprocess.run(["git", *a], cwd=here, capture_output=True, text=True, check=True)
        return out.stdout.strip()

    try:
        head = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no", *code)
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def _which(entry: dict) -> tuple[str, str, int, str, str | None]:
    """The (row, column) of a cell's JSON entry."""
    variant = None if entry["variant"] == "default" else entry["variant"]
    return entry["policy"], entry["correspondence"], entry["num_demos"], entry["task"], variant


def record_missing(root: Path, tasks: list[str], num: int, workers: SimWorkers | None = None) -> None:
    for task in tasks:  # one dataset per world (demos_for), so one task at a time
        where = demos_for(root, task)
        if workers is not None:
            res = ensure_demos_of([(task, 0)], num, where, workers=workers)[0]
        else:
            res = ensure_demos(task, num, 0, where)
        if res is not None:
            print(f"recorded demos of {task}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("runs/bench"))
    ap.add_argument("--demos", type=Path, default=None)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--backends", default="oracle,sift",
                    help="matchers, each optionally with settings: sift:coarse_color=gray:refine_radius=2")
    ap.add_argument("--num-demos", default="10,5,1")
    ap.add_argument("--columns", default="all")
    ap.add_argument("--baselines", default="replay,pose-oracle")
    ap.add_argument("--cross-view", default=None,
                    help="matcher for the cross-view safety check of tether/replay rows (default off)")
    ap.add_argument("--resume", action="store_true", help="keep the cells already in the JSON")
    ap.add_argument("--workers", type=int, default=1, help="Ray workers (1: in this process, no Ray)")
    ap.add_argument("--address", default=None, help="Ray cluster: auto or ray://HOST:10001")
    args = ap.parse_args()
    pool = sim_workers(args.workers, args.address)
    try:
        run(args, pool)
    finally:
        if pool is not None:
            pool.close()


def run(args: argparse.Namespace, pool: SimWorkers | None) -> None:
    t_start = time.perf_counter()  # this run's wall time (cells kept by --resume cost none)
    code = commit()  # read once: commits made while the run goes on do not change what it runs
    demos = args.demos or args.out / "demos"
    cols = columns(args.columns)
    ready: set[str] = set()  # demos are recorded (when missing) just before a task's first cell
    rows = [("tether", b, k) for b in args.backends.split(",") if b
            for k in (int(x) for x in args.num_demos.split(","))]
    rows += [(p, args.backends.split(",")[0] if p == "replay" else "none", 10)
             for p in args.baselines.split(",") if p]
    results = []
    cell: dict[tuple[str, str, int, str, str | None], float] = {}
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "policy_table.json"
    done: dict[tuple, dict] = {}
    if args.resume and path.exists():
        for e in json.loads(path.read_text())["rows"]:
            v = None if e["variant"] == "default" else e["variant"]
            b = "none" if e["policy"] == "pose-oracle" else e["correspondence"]
            done[(e["policy"], b, e["num_demos"], e["task"], v, e["cross_view"], e["trials"])] = e
    planned = {(policy, backend, k, task, variant, args.cross_view, args.trials)
               for policy, backend, k in rows for task, variant in cols}
    others = [e for key, e in done.items() if key not in planned]  # other cells stay in the JSON
    todo = []  # (row, column) of the cells to run, in table order
    for policy, backend, k in rows:
        for task, variant in cols:
            key = (policy, backend, k, task, variant, args.cross_view, args.trials)
            if key in done:
                entry = done[key]
                results.append(entry)
                cell[(policy, backend, k, task, variant)] = entry["success_rate"]
            else:
                todo.append((policy, backend, k, task, variant))

    def cell_kwargs(policy: str, backend: str, k: int, task: str, variant: str | None) -> dict:
        """What a cell runs, as :func:`evaluate_policy` and :func:`make_cell` take it."""
        return {"task": task, "demos": demos_for(demos, task), "policy": policy, "num_demos": k,
                "variant": variant, "correspondence": backend if backend != "none" else "oracle",
                "cross_view": args.cross_view}

    def finished(which: tuple[str, str, int, str, str | None], res: EvalResult, wall_s: float) -> None:
        policy, backend, k, task, variant = which
        entry = {**res.summary(), "cross_view": args.cross_view, "latency": latency_split(res),
                 "ci95": wilson(res.successes, res.trials), "seed": args.seed, "commit": code,
                 "wall_s": wall_s, "failures": [r.reason for r in res.results if not r.success],
                 "trials_log": res.to_dict()["results"]}
        if policy == "pose-oracle":
            entry["correspondence"] = "none"
        results.append(entry)
        cell[which] = res.success_rate
        print(f"{policy:11s} {backend:7s} k={k:2d} {task}{':' + variant if variant else '':12s} "
              f"{res.successes}/{res.trials}  decision {res.mean_decision_s:.2f}s", flush=True)
        write()

    def write() -> None:
        path.write_text(json.dumps({"rows": others + results, "workers": args.workers,
                                    "wall_s": time.perf_counter() - t_start}, indent=2, default=float))

    if pool is None:  # one cell after another, in this process
        for which in todo:
            task = which[3]
            if task not in ready:  # demos are recorded (when missing) just before a task's first cell
                record_missing(demos, [task], 10)
                ready.add(task)
            t0 = time.perf_counter()
            res = evaluate_policy(trials=args.trials, seed=args.seed, **cell_kwargs(*which))
            finished(which, res, time.perf_counter() - t0)
    else:  # every cell at once: a worker keeps to a cell (its world, policy and demo features)
        record_missing(demos, list(dict.fromkeys(w[3] for w in todo)), 10, pool)
        cells = [make_cell(**cell_kwargs(*which)) for which in todo]
        evaluate_cells(cells, pool, trials=args.trials, seed=args.seed,
                       done=lambda j, res, span: finished(todo[j], res, span))
        order = {which: i for i, which in enumerate((*r, t, v) for r in rows for t, v in cols)}
        results.sort(key=lambda e: order.get(_which(e), -1))  # table order, not the finishing order
        write()
    header = [f"{t}{' (' + v + ')' if v else ''}" for t, v in cols]
    print("\n| policy | correspondence | demos | " + " | ".join(header) + " |")
    print("|---" * (3 + len(cols)) + "|")
    for policy, backend, k in rows:
        shown = [f"{cell[(policy, backend, k, t, v)]:.2f}" for t, v in cols]
        print(f"| {policy} | {backend} | {k} | " + " | ".join(shown) + " |")
    lat = [r["latency"] for r in results if r["policy"] == "tether" and r["num_demos"] == 10]
    if lat:
        keys = ("matching", "triangulation", "warping")
        split = ", ".join(f"{key} {np.mean([x[key] for x in lat]):.3f}" for key in keys)
        print(f"\nDecision latency with 10 demos (mean s): {split}")
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
