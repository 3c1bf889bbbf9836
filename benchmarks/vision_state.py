"""Play's vision components scored against the simulator's truth, on play-like scenes.

    python benchmarks/vision_state.py --demos runs/bench/vision/demos --out runs/bench/vision \
        [--scenes 300] [--stuck 0.3] [--rollouts 120] [--seed 0]

Scenes: random play states (any task applicable), states laid out for each task, and stuck states
(a fruit lying on the table, the shelf or in the bowl; the container on its side; an object off
the table; an object out of reach), with the default noisy cameras. For each scene the estimator
(learned from the demos and an empty-cell view, nothing else) is compared with the truth per
predicate (location, upright, on the table, in reach), the vision planner's first task is scored
against the task-library search on the true state, and the vision intervention detector against
the true causes. Rollouts of the Tether policy (sift) and of the unwarped replay baseline (which
fails often) give the vision judge's precision and recall. Prints tables, writes JSON and pictures
of every wrong estimate under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np

from tether.correspondence.registry import make_matcher
from tether.interfaces import JudgeContext, PlannerError
from tether.perception.estimator import SceneEstimator
from tether.perception.viz import draw_estimate
from tether.play.loop import plan_correct
from tether.play.planners import bfs_plan
from tether.play.record import PlanStep
from tether.play.stats import claim_matches, wilson
from tether.play.vision import VisionDetector, VisionJudge, _read_state, estimate_summary
from tether.policies import NoFeasibleDemoError, PolicyConfig, make_policy
from tether.sim.demos import ensure_demos
from tether.sim.evaluation import task_spec
from tether.sim.perception import cell_setup
from tether.sim.play import SimInterventionDetector
from tether.sim.stuck import STUCK, stuck_scene
from tether.sim.world import SimWorld
from tether.summary import load_summaries
from tether.tasks import TaskLibrary
from tether.world import Recording

PREDICATES = ("location", "upright", "on_table", "in_reach")
def scenes(world: SimWorld, rng: np.random.Generator, n: int, stuck_share: float, tasks: list[str]):
    for i in range(n):
        if i < int(n * stuck_share):
            kind = STUCK[i % len(STUCK)]
            stuck_scene(world, rng, kind)
            yield kind
        elif i % 2:
            world.truth.reset_scene(rng, tasks[i % len(tasks)])
            yield "task layout"
        else:
            world.truth.reset_scene(rng, None)
            yield "random play state"


def _save_miss(folder: Path, name: str, obs, est: SceneEstimator, e, truth) -> str:
    folder.mkdir(parents=True, exist_ok=True)
    img = draw_estimate({c: obs.images[c] for c in est.setup.cameras}, obs.calibrations, e, est.last_masks,
                        {r: truth[r]["location"] for r in truth})
    cv2.imwrite(str(folder / name), np.ascontiguousarray(img[..., ::-1]))
    return name


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path("runs/bench/vision"))
    ap.add_argument("--scenes", type=int, default=300)
    ap.add_argument("--stuck", type=float, default=0.3, help="share of stuck scenes")
    ap.add_argument("--rollouts", type=int, default=120, help="judged rollouts (half tether, half replay)")
    ap.add_argument("--demos-per-task", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json-name", default="vision_state.json")
    args = ap.parse_args()
    lib = TaskLibrary.default()
    for i, task in enumerate(lib.names):
        ensure_demos(task, args.demos_per_task, i * 100, args.demos)
    world = SimWorld()
    t0 = time.perf_counter()
    setup = cell_setup(world)
    demos = {t: load_summaries(args.demos, t, limit=args.demos_per_task) for t in lib.names}
    est = SceneEstimator.learn(setup, [d for ds in demos.values() for d in ds], lib.specs)
    learn_s = time.perf_counter() - t0
    print(f"learned in {learn_s:.1f} s: shapes {est.shapes}", flush=True)
    detector = VisionDetector(est, lib)
    truth_detector = SimInterventionDetector(world.truth, lib)
    read = _read_state(est)
    rng = np.random.default_rng([args.seed, 5])
    hits = {p: 0 for p in PREDICATES}
    counts = {p: 0 for p in PREDICATES}
    det = {"tp": 0, "fp": 0, "fn": 0, "tn": 0}
    plans = {"correct": 0, "wrong": 0, "no plan": 0}
    per_kind: dict[str, dict[str, int]] = {}
    misses, est_s = [], []
    miss_dir = args.out / "misses"
    for i, kind in enumerate(scenes(world, rng, args.scenes, args.stuck, lib.names)):
        obs = world.observe()
        t = time.perf_counter()
        e = est.estimate(obs)
        est_s.append(time.perf_counter() - t)
        truth = world.truth.role_state()
        wrong = []
        seen = estimate_summary(e)
        for role in e.objects:
            for p, ok in claim_matches(seen[role], truth[role]).items():
                counts[p] += 1
                hits[p] += ok
                if not ok:
                    wrong.append(f"{role}.{p}")
        row = per_kind.setdefault(kind, {"scenes": 0, "all_right": 0})
        row["scenes"] += 1
        row["all_right"] += not wrong
        if wrong:
            misses.append({"scene": i, "kind": kind, "wrong": wrong, "picture": _save_miss(
                miss_dir, f"{i:04d}.png", obs, est, e, truth)})
        true_cause = truth_detector.detect(obs, [], progress=False)
        seen_cause = detector.detect(obs, [], progress=False)
        key = ("t" if (seen_cause is None) == (true_cause is None) else "f") + ("p" if seen_cause else "n")
        det[key] += 1
        if true_cause is None:
            target = lib.names[int(rng.integers(len(lib.names)))]
            try:
                steps = bfs_plan(lib, read(obs), target)
            except PlannerError:
                plans["no plan"] += 1
            else:
                ok = plan_correct(lib, truth, PlanStep(target, tuple(steps), "vision", False))
                plans["correct" if ok else "wrong"] += 1
    # the judge on rollouts: half warped (mostly successes), half replayed (mostly failures)
    judge = VisionJudge(est)
    conf = {"tp": 0, "fp": 0, "fn": 0, "tn": 0}
    judged = []
    matcher = make_matcher("sift")
    for k in range(args.rollouts):
        task = lib.names[k % len(lib.names)]
        policy_name = "tether" if (k // len(lib.names)) % 2 == 0 else "replay"
        policy = make_policy(policy_name, demos[task], matcher=matcher,
                             config=PolicyConfig.for_world(world, task_spec(task)))
        world.truth.reset_scene(rng, task)
        before = world.observe()
        try:
            plan = policy.plan(before)
        except NoFeasibleDemoError:
            continue
        world.execute(plan.actions, record=Recording(task, task))
        world.go_home()
        after = world.observe()
        true = world.truth.evaluate(task, before.frame_id).success
        v = judge.judge(before, after, JudgeContext(lib.get(task)))
        conf[("t" if v.success == true else "f") + ("p" if v.success else "n")] += 1
        judged.append({"task": task, "policy": policy_name, "truth": true, "verdict": v.success,
                       "reason": v.reasoning})
        print(f"rollout {k}: {task} {policy_name} truth={true} judge={v.success} ({v.reasoning})", flush=True)
    world.close()
    acc = {p: hits[p] / counts[p] for p in PREDICATES}
    n_plans = sum(plans.values())
    prec = conf["tp"] / max(conf["tp"] + conf["fp"], 1)
    rec = conf["tp"] / max(conf["tp"] + conf["fn"], 1)
    d_rec = det["tp"] / max(det["tp"] + det["fn"], 1)
    d_fa = det["fp"] / max(det["fp"] + det["tn"], 1)
    result = {
        "scenes": args.scenes, "stuck_share": args.stuck, "seed": args.seed, "learn_s": learn_s,
        "estimate_s_median": float(np.median(est_s)),
        "predicate_accuracy": acc, "predicate_ci95": {p: wilson(hits[p], counts[p]) for p in PREDICATES},
        "predicate_counts": counts, "per_kind": per_kind,
        "planner": {**plans, "correct_rate": plans["correct"] / max(n_plans, 1),
                    "correct_ci95": wilson(plans["correct"], n_plans)},
        "detector": {**det, "recall": d_rec, "false_alarm_rate": d_fa,
                     "recall_ci95": wilson(det["tp"], det["tp"] + det["fn"])},
        "judge": {**conf, "precision": prec, "recall": rec, "n": len(judged),
                  "precision_ci95": wilson(conf["tp"], conf["tp"] + conf["fp"]),
                  "recall_ci95": wilson(conf["tp"], conf["tp"] + conf["fn"])},
        "misses": misses, "rollouts": judged,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / args.json_name).write_text(json.dumps(result, indent=2, default=float))
    print("\n| predicate | accuracy | 95 % CI | n |\n|---|---|---|---|")
    for p in PREDICATES:
        lo, hi = result["predicate_ci95"][p]
        print(f"| {p} | {acc[p]:.3f} | {lo:.3f}–{hi:.3f} | {counts[p]} |")
    print("\n| component | score |\n|---|---|")
    print(f"| planner correct | {result['planner']['correct_rate']:.3f} ({plans}) |")
    print(f"| detector recall / false alarms | {d_rec:.3f} / {d_fa:.3f} ({det}) |")
    print(f"| judge precision / recall | {prec:.3f} / {rec:.3f} ({conf}) |")
    print(f"| estimate time (median) | {result['estimate_s_median'] * 1e3:.0f} ms |")
    print(f"\nwrote {args.out / args.json_name} ({len(misses)} wrong estimates pictured in {miss_dir})")


if __name__ == "__main__":
    main()
