"""How a DP checkpoint's pineapple-table-bowl trials went wrong, from the simulator's state, step by step.

    MUJOCO_GL=egl PYTHONPATH=/work/wt/s19/src python benchmarks/results/downstream/s19/failures.py \
        --name play --ckpt runs/downstream/s19/spread60k/pineapple-table-bowl \
        --logs 'benchmarks/results/downstream/s19/trials/pineapple-table-bowl-dp-spread-warm60k-seed*.json'

Re-runs every failed trial of the logs and, for reference, as many successful ones (the first by seed
and trial), exactly as ``tether learn eval`` ran them (same scene, camera noise and sampling seeds;
run it on the code that evaluated them), and checks that each ends as its log says. This is a
harness-side diagnosis: it reads the simulator's truth (fruit pose, TCP, finger opening) after every
control step; the policy still sees only the world's observations. Per trial:

- ``grasps``: every stretch of closing commands, with where the TCP was when it began (``aim_mm``:
  from the fruit's start; ``grasp_mm``: from the fruit then), how far the fruit had been pushed in xy
  before it (``pushed_mm``), the finger opening 5 steps in (``width_mm``; near 0: closed on air) and
  the fruit's highest rise during it (``lift_mm``);
- ``lift_mm``: the fruit's highest rise above its start; ``kind``: what happened, from these.

Writes ``failures-NAME.json`` beside this file and prints a table of kinds and of grasp points by
outcome.
"""

from __future__ import annotations

import argparse
import glob
import json
from collections import Counter
from pathlib import Path

import numpy as np

from tether.learn.predictor import ChunkPolicy
from tether.learn.rollout import rollout
from tether.sim.challenge.config import scene_for
from tether.sim.config import load_config
from tether.sim.evaluation import trial_noise_seed, trial_rng
from tether.sim.world import SimWorld

HERE = Path(__file__).parent
TASK = "pineapple-table-bowl"
SETTLE = 5  # steps after the first closing command at which the finger opening is read
AIR_MM = 8.0  # a finger opening below this after closing: nothing between the fingers
LIFT_MM = 50.0  # a fruit risen more than this was carried (a carried one rises ~170 mm)


class Traced:
    """The world, with the simulator's fruit, TCP and fingers read after every executed action."""

    def __init__(self, sim: SimWorld) -> None:
        self._sim = sim
        self.rows: list[list[float]] = []

    def __getattr__(self, name: str):
        return getattr(self._sim, name)

    def execute(self, actions, *, record=None):
        acts = np.asarray(actions, float)

        def step(i: int) -> None:
            fruit = self._sim.object_pose(self._sim.fruit).position
            tcp, _ = self._sim.tcp_pose()
            self.rows.append([*fruit, *tcp, self._sim.finger_width(), acts[i, 7]])

        return self._sim.execute(actions, record=record, on_step=step)


def closings(grip: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) step of every stretch of closing commands."""
    closed = np.r_[False, grip > 0.5, False]
    edges = np.nonzero(np.diff(closed.astype(int)))[0]
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def classify(rows: np.ndarray, start: np.ndarray, success: bool, reason: str) -> dict:
    fruit, tcp, width, grip = rows[:, :3], rows[:, 3:6], rows[:, 6], rows[:, 7]
    lift = float((fruit[:, 2].max() - start[2]) * 1000)
    out: dict = {"lift_mm": round(lift, 1), "steps": len(rows)}
    grasps = []
    for a, b in closings(grip):
        j = min(a + SETTLE, b)
        grasps.append(
            {
                "steps": [a, b],
                "aim_mm": ((tcp[a] - start) * 1000)
                .round(1)
                .tolist(),  # where it closed, from the fruit's start
                "grasp_mm": ((tcp[a] - fruit[a]) * 1000).round(1).tolist(),  # ... from the fruit then
                "pushed_mm": round(float(np.linalg.norm(fruit[a, :2] - start[:2]) * 1000), 1),
                "width_mm": round(float(width[j] * 1000), 1),
                "lift_mm": round(float((fruit[a : b + 1, 2].max() - start[2]) * 1000), 1),
            }
        )
    out["grasps"] = grasps
    if success:
        kind = "success"
    elif "fallen" in reason:
        kind = "knocked over"
    elif not grasps:
        kind = "never closed"
    elif any(g["lift_mm"] > LIFT_MM for g in grasps):
        kind = "carried, then dropped or placed wrong"
    elif all(g["width_mm"] < AIR_MM for g in grasps):
        kind = "closed on air"
    else:
        kind = "held but not lifted"
    return {**out, "kind": kind}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--name", required=True, help="the row's short name (names the output)")
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--logs", required=True, help="glob of the row's `tether learn eval --log` files")
    args = ap.parse_args()
    logs = [json.loads(Path(p).read_text()) for p in sorted(glob.glob(args.logs))]
    if not logs:
        raise SystemExit(f"no logs match {args.logs}")
    trials = [(d["seed"], r) for d in logs for r in d["results"]]
    failed = [(s, r) for s, r in trials if not r["success"]]
    wanted = failed + [(s, r) for s, r in trials if r["success"]][: len(failed)]
    by_seed: dict[int, list[dict]] = {}
    for s, r in wanted:
        by_seed.setdefault(s, []).append(r)
    max_steps = logs[0]["max_steps"]
    sim = SimWorld(scene_for(TASK, load_config(None)))
    world = Traced(sim)
    out = []
    try:
        for seed in sorted(by_seed):
            policy = ChunkPolicy(args.ckpt, None, seed=seed)
            for r in sorted(by_seed[seed], key=lambda r: r["trial"]):
                t = r["trial"]
                sim.truth.reset_scene(trial_rng(seed, t), TASK)
                sim.seed_noise(trial_noise_seed(seed, t))
                start_state = sim.truth.snapshot()
                start = sim.object_pose(sim.fruit).position.copy()
                world.rows = []
                policy.reset(seed=seed * 100_003 + t)
                rollout(
                    world,
                    policy,
                    max_steps=max_steps,
                    done=lambda s=start_state: sim.truth.evaluate(TASK, s).success,
                )
                outcome = sim.truth.evaluate(TASK, start_state)
                row = classify(np.array(world.rows), start, outcome.success, outcome.reason)
                row.update(
                    seed=seed,
                    trial=t,
                    success=outcome.success,
                    reason=outcome.reason,
                    logged_success=r["success"],
                    reproduced=outcome.success == r["success"],
                )
                out.append(row)
                print(
                    f"seed {seed} trial {t:2d}: {row['kind']}"
                    + ("" if row["reproduced"] else "  (NOT as logged)")
                )
    finally:
        sim.close()
    kinds = Counter(r["kind"] for r in out)
    print(
        f"\n{args.name}: {len(failed)} failures of {len(trials)} trials, {len(out) - len(failed)} "
        f"successes for reference; reproduced {sum(r['reproduced'] for r in out)}/{len(out)}"
    )
    for k, n in kinds.most_common():
        print(f"  {n:3d} {k}")
    print(
        "\nfirst closing of each trial, by outcome:\n| outcome | trials | closed at, from the fruit's start: "
        "x / y / z mean (std), mm | pushed before closing, mean (mm) | width after closing, mean (mm) | "
        "closings per trial |\n|---|---|---|---|---|---|"
    )
    summary = {}
    for k in kinds:
        mine = [r for r in out if r["kind"] == k and r["grasps"]]
        if not mine:
            continue
        first = [r["grasps"][0] for r in mine]
        aim = np.array([g["aim_mm"] for g in first])
        summary[k] = {
            "trials": len(mine),
            "aim_mean_mm": aim.mean(0).round(1).tolist(),
            "aim_std_mm": aim.std(0).round(1).tolist(),
            "pushed_mean_mm": round(float(np.mean([g["pushed_mm"] for g in first])), 1),
            "width_mean_mm": round(float(np.mean([g["width_mm"] for g in first])), 1),
            "closings_mean": round(float(np.mean([len(r["grasps"]) for r in mine])), 2),
        }
        s = summary[k]
        xyz = " / ".join(f"{m:.1f} ({d:.1f})" for m, d in zip(s["aim_mean_mm"], s["aim_std_mm"], strict=True))
        print(
            f"| {k} | {len(mine)} | {xyz} | {s['pushed_mean_mm']} | {s['width_mean_mm']} | "
            f"{s['closings_mean']} |"
        )
    result = {
        "name": args.name,
        "checkpoint": args.ckpt,
        "logs": args.logs,
        "trials": len(trials),
        "failures": len(failed),
        "kinds": dict(kinds.most_common()),
        "by_kind": summary,
        "per_trial": out,
    }
    (HERE / f"failures-{args.name}.json").write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
