"""Downstream learning: Diffusion Policies trained on scripted demos and on play data, in simulation.

    python benchmarks/downstream.py --demos-root runs/demos --work runs/downstream \
        [--play runs/play/play] [--tasks pineapple-table-bowl,bowl-table-shelf] [--equal N,N] \
        [--steps 4000] [--trials 20] [--seed 0] [--encoders efficientnet-lite0,cnn] \
        [--compare-task pineapple-table-bowl] [--out benchmarks/results/downstream]

Rows per task, all with the same training budget (``--steps`` optimiser steps at the default
batch) and the same 20 trial scenes (``tether.sim.evaluation.trial_rng``; the evaluator refuses a
trial that reproduces a training scene):

- ``tether``: the Tether policy with 10 demos (sift), the play policy, on the same trials;
- ``dp-demos10``: DP on the first 10 scripted demos of ``--demos-root/<task>``;
- ``dp-demosN``: DP on the first N scripted demos, N = the play run's successes of that task
  (``--play``), or ``--equal`` when no play run is given;
- ``dp-play``: DP on the play run's successes of the task (only with ``--play``), and, when the
  play run retrained as it went (``tether play --train-every``), that curve;
- ``dp-play-curve`` (not by default): rows ``dp-play@K``, DP on the successes committed in the first
  K play attempts (``--curve-at``), what ``--train-every`` would have trained then; with
  ``dp-play`` they give the curve of success against play attempts at this benchmark's budget.

On ``--compare-task`` the ``dp-demosN`` row is also trained with every other encoder of
``--encoders`` (row ``dp-demosN-compare``, ``--compare-steps`` steps), to measure success per
CPU-hour of training (encoder caching included).
Everything is resumable: checkpoints resume, finished rows are read back from ``--work``. Prints
a table and writes ``downstream.json``, per-trial logs and ``downstream.png`` to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np

from tether.data import EpisodeDataset
from tether.learn.config import DataConfig, EncoderConfig, PolicyConfig, TrainConfig
from tether.play.stats import wilson

TASKS = ("pineapple-table-bowl", "bowl-table-shelf")
# successes per task of the last 500-attempt play run (old stack, scene v3, benchmarks/results/play_v3)
EQUAL_DEFAULT = {"pineapple-table-bowl": 79, "bowl-table-shelf": 84}



def successes_in(roots: list[Path], task: str, first: int | None = None) -> int:
    """Successful episodes of ``task``; with ``first``, only among the first ``first`` committed
    episodes of the datasets taken one after another (for play runs: what ``tether play
    --train-every`` would have trained on after that many attempts, the runs played in order)."""
    n, left = 0, first
    for root in roots:
        metas = sorted(EpisodeDataset.open(root).episodes_meta(), key=lambda m: int(m["index"]))
        n += sum(m["task"] == task and bool(m["success"]) for m in metas[:left])
        if left is not None:
            left = max(0, left - len(metas))
    return n


def demo_sets(root: Path, task: str) -> list[Path]:
    """The task's demo datasets: ``<root>/<task>`` first, then ``<root>/<task>+*`` by name."""
    return [root / task, *sorted(p for p in root.glob(f"{task}+*") if (p / "meta" / "info.json").is_file())]


def train_row(data: list[Path], ckpt: Path, task: str, encoder: str, episodes: int | None,
              steps: int, stop_at: int | None, threads: int | None = None, head: str = "keypoints"
              ) -> dict[str, Any]:
    """Train (or resume) one row's policy; CPU seconds of caching are summed over calls."""
    from tether.learn.train import train

    pcfg = PolicyConfig(task, replace(DataConfig(), max_episodes=episodes),
                        EncoderConfig(name=encoder, head=head))
    tcfg = replace(TrainConfig(), steps=steps, checkpoint_every=100)
    if threads is not None:  # not part of what a run computes (resumable with another value)
        tcfg = replace(tcfg, threads=threads)
    res = train(data, ckpt, pcfg, tcfg, until_step=stop_at)
    spent = cache_cpu_so_far(ckpt) + res.cache_cpu_s
    (ckpt / "cache_cpu.json").write_text(json.dumps({"cache_cpu_s": spent}))
    return {**res.to_dict(), "cache_cpu_s": spent}


def cache_cpu_so_far(ckpt: Path) -> float:
    """CPU seconds spent caching for this checkpoint by earlier calls (``cache_cpu.json``)."""
    acc = ckpt / "cache_cpu.json"
    return json.loads(acc.read_text())["cache_cpu_s"] if acc.is_file() else 0.0


def trained_row(ckpt: Path) -> dict[str, Any] | None:
    """What ``train_row`` returns, read from a checkpoint without training (None: nothing there)."""
    prog_path = ckpt / "progress.json"
    if not prog_path.is_file():
        return None
    prog = json.loads(prog_path.read_text())
    return {"steps": int(prog["step"]), "episodes": int(prog["episodes"]), "frames": int(prog["frames"]),
            "final_loss": float(prog["loss"]), "cpu_s": float(prog["cpu_s"]),
            "cache_cpu_s": cache_cpu_so_far(ckpt)}


def eval_row(ckpt: Path, task: str, trials: int, seed: int, log: Path) -> dict[str, Any]:
    from tether.sim.learn_eval import evaluate_checkpoint, write_log

    if log.is_file():
        return json.loads(log.read_text())
    res = evaluate_checkpoint(ckpt, task, trials=trials, seed=seed,
                              progress=lambda r: print(f"  trial {r.trial}: "
                                                       f"{'ok' if r.success else r.reason}", flush=True))
    write_log(log, res)
    return res.to_dict()


def tether_row(demos: Path, task: str, trials: int, seed: int, log: Path) -> dict[str, Any]:
    from tether.sim.evaluation import evaluate_policy

    if log.is_file():
        return json.loads(log.read_text())
    t0 = time.process_time()
    res = evaluate_policy(task, demos, trials=trials, seed=seed, num_demos=10)
    d = {**res.to_dict(), "seed": seed, "eval_cpu_s": time.process_time() - t0}
    log.parent.mkdir(parents=True, exist_ok=True)
    log.write_text(json.dumps(d, indent=2) + "\n")
    return d


def cache_cost(data: Path, encoder: str, episodes: int = 2) -> float:
    """CPU seconds per camera frame to build an encoder's per-frame cache, ffmpeg decoding included
    (measured afresh: a row's own caching may have been spread over killed and resumed runs)."""
    from tether.learn.encoders import make_encoder

    def cpu() -> float:
        t = os.times()
        return t.user + t.system + t.children_user + t.children_system

    enc = make_encoder(EncoderConfig(name=encoder), DataConfig().image_size)
    ds = EpisodeDataset.open(data)
    n, t0 = 0, cpu()
    for i in range(min(episodes, len(ds))):
        for cam in DataConfig().cameras:
            n += len(enc.precompute(ds.read_frames(i, cam)))
    return (cpu() - t0) / max(n, 1)


def inference_latency(ckpt: Path, repeats: int = 20) -> dict[str, float]:
    """ms per 8-action chunk on a fixed pair of observations (the default InferenceConfig), with the
    machine's load; ``benchmarks/dp_latency.py`` compares the settings."""
    import torch

    from tether.learn.predictor import ChunkPolicy
    from tether.sim.world import SimWorld

    policy = ChunkPolicy(ckpt)
    world = SimWorld()
    try:
        if not hasattr(world, "observe"):
            return {}
        obs = [world.observe(policy.cameras)]
        world.execute(obs[0].robot.hold_action()[None])
        obs.append(world.observe(policy.cameras))
    finally:
        world.close()
    wall, cpu = [], []
    for i in range(repeats + 2):
        policy.reset()
        policy.act(obs)
        if i >= 2:
            wall.append(policy.last_ms)
            cpu.append(policy.last_cpu_ms)
    return {"median_ms": float(np.median(wall)), "median_cpu_ms": float(np.median(cpu)),
            "threads": torch.get_num_threads(), "load_average_1min": os.getloadavg()[0]}


def figure(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(dict.fromkeys(r["task"] for r in rows))
    names = list(dict.fromkeys(r["row"] for r in rows))
    fig, ax = plt.subplots(figsize=(2.2 + 1.6 * len(names), 3.6))
    width = 0.8 / max(1, len(tasks))
    for j, task in enumerate(tasks):
        xs, ys, lo, hi = [], [], [], []
        for i, name in enumerate(names):
            r = next((r for r in rows if r["task"] == task and r["row"] == name), None)
            if r is None:
                continue
            xs.append(i + (j - (len(tasks) - 1) / 2) * width)
            ys.append(r["success_rate"])
            lo.append(r["success_rate"] - r["ci95"][0])
            hi.append(r["ci95"][1] - r["success_rate"])
        ax.bar(xs, ys, width, yerr=[lo, hi], capsize=3, label=task)
    ax.set_xticks(range(len(names)), names, rotation=20, ha="right")
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success (20 trials, 95% CI)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos-root", type=Path, default=Path("runs/demos"),
                    help="<root>/<task> holds that task's scripted demos (tether demos record); more "
                         "recordings of it in <root>/<task>+<anything> follow them, in name order")
    ap.add_argument("--play", type=Path, action="append", default=[],
                    help="a play run's dataset (runs/play/play); repeat for several runs, which then "
                         "count as one play run of their summed attempts, in the order given")
    ap.add_argument("--work", type=Path, default=Path("runs/downstream"))
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/downstream"))
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--equal", default=None, help="N per task (comma-separated) without --play")
    ap.add_argument("--steps", type=int, default=TrainConfig().steps, help="length of the LR schedule")
    ap.add_argument("--stop-at", type=int, default=None,
                    help="steps every row trains (the budget; default --steps): rows stop there, part-way "
                         "through the schedule, when the machine cannot afford the whole of it")
    ap.add_argument("--compare-stop-at", type=int, default=None, help="the same for --compare-steps")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--encoders", default="efficientnet-lite0,cnn")
    ap.add_argument("--compare-task", default="pineapple-table-bowl")
    ap.add_argument("--compare-steps", type=int, default=None,
                    help="steps for the other encoders on --compare-task (default --steps); set it to "
                         "give them the CPU time the first encoder's row took")
    ap.add_argument("--rows", default="tether,dp-demos10,dp-demosN,dp-demosN-compare,dp-play",
                    help="also dp-play-curve: DP on the successes of the first K play attempts "
                         "(K in --curve-at)")
    ap.add_argument("--curve-at", type=lambda s: [int(k) for k in s.split(",")], default=[100, 250],
                    help="play attempts at which the dp-play-curve rows cut the play data")
    ap.add_argument("--threads", type=int, default=None,
                    help="torch threads per training (default TrainConfig's); 1 when rows run side by side")
    ap.add_argument("--head", default=EncoderConfig().head,
                    help="what the trainable head makes of a frozen encoder's maps (keypoints|flatten)")
    ap.add_argument("--collect", action="store_true",
                    help="train and evaluate nothing: report the rows whose evaluation is in --work, and "
                         "how far the others got")
    args = ap.parse_args()
    tasks = args.tasks.split(",")
    encoders = args.encoders.split(",")
    wanted = set(args.rows.split(","))
    equal = dict(zip(tasks, map(int, args.equal.split(",")), strict=True)) if args.equal else EQUAL_DEFAULT
    rows: list[dict[str, Any]] = []
    per_frame: dict[str, float] = {}
    pending: list[dict[str, Any]] = []
    for task in tasks:
        all_demos = demo_sets(args.demos_root, task)
        n_equal = successes_in(args.play, task) if args.play else equal[task]
        plan: list[tuple[str, str, list[Path], int | None, int, int | None]] = []
        if "dp-demos10" in wanted:
            plan.append(("dp-demos10", encoders[0], all_demos[:1], 10, args.steps, args.stop_at))
        if "dp-demosN" in wanted:
            plan.append((f"dp-demos{n_equal}", encoders[0], all_demos, n_equal, args.steps, args.stop_at))
        if "dp-demosN-compare" in wanted and task == args.compare_task:
            plan += [(f"dp-demos{n_equal}-{enc}", enc, all_demos, n_equal, args.compare_steps or args.steps,
                      args.compare_stop_at) for enc in encoders[1:]]
        if "dp-play" in wanted and args.play:
            plan.append(("dp-play", encoders[0], args.play, None, args.steps, args.stop_at))
        if "dp-play-curve" in wanted and args.play:
            plan += [(f"dp-play@{k}", encoders[0], args.play, successes_in(args.play, task, k),
                      args.steps, args.stop_at) for k in args.curve_at]
        tether_log = args.work / "logs" / f"{task}-tether.json"
        if "tether" in wanted and args.collect and not tether_log.is_file():
            pending.append({"task": task, "row": "tether (10 demos)"})
        elif "tether" in wanted:
            print(f"[{task}] tether, 10 demos", flush=True)
            r = tether_row(all_demos[0], task, args.trials, args.seed, tether_log)
            rows.append({"task": task, "row": "tether (10 demos)", "policy": "tether", "encoder": None,
                         "episodes": r["num_demos"], "trials": r["trials"], "successes": r["successes"],
                         "success_rate": r["success_rate"], "ci95": wilson(r["successes"], r["trials"]),
                         "train_cpu_s": 0.0})
        for name, enc, data, n, steps, stop_at in plan:
            # names as when keypoints was the default head, so earlier work folders still resume
            head = "" if args.head == "keypoints" else f"-{args.head}"
            ckpt = args.work / task / ((name if name.endswith(enc) else f"{name}-{enc}") + head)
            log = args.work / "logs" / f"{task}-{name}{head}.json"
            if args.collect:  # read what is there; never train (other --play data must not matter)
                tr = trained_row(ckpt)
                if tr is None or not log.is_file():
                    pending.append({"task": task, "row": name, "encoder": enc,
                                    "steps_reached": tr["steps"] if tr else 0, "budget": stop_at or steps,
                                    "cpu_s": tr["cpu_s"] if tr else 0.0,
                                    "loss": tr["final_loss"] if tr else None})
                    continue
            else:
                have = successes_in(data, task)
                if n is not None and have < n:
                    print(f"[{task}] {name}: {data} has {have} successful episodes, {n} wanted: skipped",
                          flush=True)
                    continue
                print(f"[{task}] {name}: train {enc} on {n or have} episodes of {data}", flush=True)
                tr = train_row(data, ckpt, task, enc, n, steps, stop_at, args.threads, args.head)
                print(f"[{task}] {name}: evaluate {args.trials} trials", flush=True)
            ev = eval_row(ckpt, task, args.trials, args.seed, log)
            if enc not in per_frame:
                per_frame[enc] = cache_cost(data[0], enc)
            cache_s = per_frame[enc] * tr["frames"] * len(DataConfig().cameras)
            cpu_h = (tr["cpu_s"] + cache_s) / 3600
            rows.append({"task": task, "row": name, "policy": "diffusion", "encoder": enc,
                         "head": args.head, "checkpoint": str(ckpt),
                         "data": [str(d) for d in data], "episodes": tr["episodes"], "frames": tr["frames"],
                         "steps": tr["steps"], "schedule_steps": steps, "final_loss": tr["final_loss"],
                         "trials": ev["trials"],
                         "successes": ev["successes"], "success_rate": ev["success_rate"],
                         "ci95": wilson(ev["successes"], ev["trials"]), "train_cpu_s": tr["cpu_s"],
                         "cache_cpu_s": cache_s, "cache_cpu_s_logged": tr["cache_cpu_s"],
                         "success_per_cpu_hour": ev["success_rate"] / cpu_h,
                         "mean_step_ms": ev["mean_step_ms"], "mean_step_cpu_ms": ev.get("mean_step_cpu_ms"),
                         "latency": inference_latency(ckpt)})
    # the retrainings of ``tether play --train-every`` (if the run had them), and the same points
    # retrained after the run (rows dp-play@K) with this benchmark's budget
    from tether.learn.schedule import curve as play_curve

    curve, attempts_total = [], 0
    for run in args.play:  # a later run's retrainings come after all of the earlier runs' attempts
        curve += [{**c, "attempts": c["attempts"] + attempts_total} for c in play_curve(run.parent)]
        attempts_total += len(EpisodeDataset.open(run).episodes_meta())
    for r in rows:
        name = r["row"]
        if name == "dp-play" or name.startswith("dp-play@"):
            k = int(name.split("@")[1]) if "@" in name else attempts_total
            curve.append({"task": r["task"], "attempts": k, "train_episodes": r["episodes"],
                          "successes": r["successes"], "trials": r["trials"],
                          "success_rate": r["success_rate"], "checkpoint": r["checkpoint"],
                          "source": "retrained after play on the successes committed by then"})
    out = {"cache_cpu_s_per_frame": per_frame,
           "schedule_steps": args.steps, "stop_at": args.stop_at, "trials": args.trials, "seed": args.seed,
           "tasks": tasks, "rows": rows, "not_evaluated": pending,
           "play": [str(p) for p in args.play], "curve": curve,
           "load_average_end": os.getloadavg()[0]}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "downstream.json").write_text(json.dumps(out, indent=2) + "\n")
    for log in (args.work / "logs").glob("*.json"):
        (args.out / "trials").mkdir(exist_ok=True)
        (args.out / "trials" / log.name).write_text(log.read_text())
    figure(rows, args.out / "downstream.png")
    print("| task | row | encoder | episodes | success | 95% CI | train CPU-min | success / CPU-h "
          "| ms/chunk |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        cpu = (r["train_cpu_s"] + r.get("cache_cpu_s", 0.0)) / 60
        spch = f"{r['success_per_cpu_hour']:.2f}" if "success_per_cpu_hour" in r else "–"
        ms = f"{r['latency'].get('median_ms', float('nan')):.0f}" if r.get("latency") else "–"
        print(f"| {r['task']} | {r['row']} | {r['encoder'] or '–'} | {r['episodes']} | "
              f"{r['success_rate']:.2f} | "
              f"{r['ci95'][0]:.2f}–{r['ci95'][1]:.2f} | {cpu:.1f} | {spch} | {ms} |")


if __name__ == "__main__":
    main()
