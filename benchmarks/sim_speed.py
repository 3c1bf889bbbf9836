"""Simulator speed (x real time) by camera count and resolution, and scripted-expert success.

    python benchmarks/sim_speed.py --out runs/bench [--seeds 20] [--speed-steps 300]
        [--scenes play,challenge] [--trial-seed S]   (--seeds 0: speed only; --speed-steps 0: experts only)

Speed counts everything a recording step does except video encoding: IK, physics sub-steps and
rendering every camera. Success comes from the simulator's task predicates. ``challenge`` adds
each challenge task's scene (its fixtures, and the sponge's mark tracking) at 2 cameras, 320x240,
and the challenge experts' success. The load average is recorded beside the numbers.

Expert scenes are ``default_rng(i)``, i < seeds (the seeds the experts were developed on), or, with
``--trial-seed S``, the policy table's trial scenes ``trial_rng(S, i)``: disjoint from the demos'
and from the development seeds, so a held-out measure. Every trial is in the JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from tether.sim import tasks
from tether.sim.challenge import CHALLENGE_TASK_NAMES
from tether.sim.challenge.config import scene_for
from tether.sim.evaluation import trial_rng
from tether.sim.expert import ScriptedExpert
from tether.sim.scene import RENDER_SLICES, RENDER_STACKS
from tether.sim.world import SimWorld


def speed(num_cams: int, width: int, height: int, steps: int, task: str = "pineapple-table-bowl",
          tessellation: tuple[int, int] | None = None) -> float:
    cfg = scene_for(task)
    cams = {n: replace(c, width=width, height=height) for n, c in cfg.cameras.items()}
    names = ["left", "right", "wrist"][:num_cams]
    world = SimWorld(replace(cfg, cameras=cams), cameras=names)
    if tessellation is not None:  # before the first render: the renderer's context is built then
        world.model.vis.quality.numslices, world.model.vis.quality.numstacks = tessellation
    rng = np.random.default_rng(0)
    done, wall = 0, 0.0
    while done < steps:
        world.truth.reset_scene(rng, task)
        plan = ScriptedExpert(world, rng).plan(task)
        t0 = time.perf_counter()
        for a in plan[: steps - done]:
            world.step(a)
            if names:
                world.render()
        wall += time.perf_counter() - t0
        done += min(len(plan), steps - done)
    world.close()
    return done * world.dt / wall


def scene_rng(i: int, trial_seed: int | None) -> np.random.Generator:
    """Scene ``i``: a development seed, or trial ``i`` of the policy table's seed ``trial_seed``."""
    return np.random.default_rng(i) if trial_seed is None else trial_rng(trial_seed, i)


def expert_success(seeds: int, names: tuple[str, ...] = tasks.TASK_NAMES,
                   trial_seed: int | None = None) -> dict[str, dict]:
    out = {}
    for task in names:
        world = SimWorld(scene_for(task), render=False, cameras=[])
        wins, fails, log = 0, [], []
        for i in range(seeds):
            rng = scene_rng(i, trial_seed)
            world.truth.reset_scene(rng, task)
            start = world.truth.snapshot()
            res = world.execute(ScriptedExpert(world, rng).plan(task))
            if res.aborted:
                ok, reason = False, f"aborted: {res.reason}"
            else:
                outcome = world.truth.evaluate(task, start)
                ok, reason = outcome.success, outcome.reason
            wins += ok
            log.append({"trial": i, "success": bool(ok), "reason": reason})
            if not ok:
                fails.append(f"{'trial' if trial_seed is not None else 'seed'} {i}: {reason}")
            print(f"expert {task} {i}: {reason}", flush=True)
        out[task] = {"successes": wins, "trials": seeds, "rate": wins / seeds, "failures": fails,
                     "scenes": "dev default_rng(i)" if trial_seed is None else f"trial_rng({trial_seed}, i)",
                     "trials_log": log}
        world.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("runs/bench"))
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--speed-steps", type=int, default=300)
    ap.add_argument("--scenes", default="play", help="play, challenge or play,challenge")
    ap.add_argument("--tessellation", default=None, metavar="SLICESxSTACKS",
                    help="curved primitives' tessellation (28x16: MuJoCo's default); default: the scene's")
    ap.add_argument("--trial-seed", type=int, default=None,
                    help="expert scenes from the policy table's trial seeds (held out), not dev seeds")
    args = ap.parse_args()
    scenes = args.scenes.split(",")
    tess = None
    if args.tessellation:
        slices, _, stacks = args.tessellation.partition("x")
        tess = (int(slices), int(stacks))
    load_before = os.getloadavg()
    rows = []
    if args.speed_steps <= 0:  # experts only
        scenes_speed: list[str] = []
    else:
        scenes_speed = scenes
    if "play" in scenes_speed:
        for w, h in ((320, 240), (640, 480)):
            for n in (0, 2, 3):
                if n == 0 and w == 640:
                    continue
                rows.append({"scene": "play", "cameras": n, "resolution": f"{w}x{h}",
                             "x_real_time": round(speed(n, w, h, args.speed_steps, tessellation=tess), 2)})
    if "challenge" in scenes_speed:
        for task in CHALLENGE_TASK_NAMES:
            for n in (0, 2):
                rows.append({"scene": task, "cameras": n, "resolution": "320x240",
                             "x_real_time": round(speed(n, 320, 240, args.speed_steps, task, tess), 2)})
    names = (tasks.TASK_NAMES if "play" in scenes else ()) + (
        CHALLENGE_TASK_NAMES if "challenge" in scenes else ())
    success = expert_success(args.seeds, names, args.trial_seed) if args.seeds > 0 else {}
    load = {"before": load_before, "after": os.getloadavg(), "cpus": os.cpu_count()}
    print("\n## Simulator speed (15 Hz control, 30 physics sub-steps, IK each step)\n")
    print(f"load average before {load_before[0]:.1f}, after {load['after'][0]:.1f} on {load['cpus']} CPUs\n")
    print("| scene | cameras | resolution | x real time |\n|---|---|---|---|")
    for r in rows:
        res = r["resolution"] if r["cameras"] else "-"
        print(f"| {r['scene']} | {r['cameras']} | {res} | {r['x_real_time']:.1f} |")
    scenes_of = "dev seeds" if args.trial_seed is None else f"trial scenes of seed {args.trial_seed}"
    print(f"\n## Scripted expert success ({args.seeds} {scenes_of}, simulator predicates)\n")
    print("| task | successes | rate |\n|---|---|---|")
    for t, s in success.items():
        print(f"| {t} | {s['successes']}/{s['trials']} | {s['rate']:.2f} |")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "sim_speed.json"
    tess_used = args.tessellation or f"{RENDER_SLICES}x{RENDER_STACKS}"
    path.write_text(json.dumps({"speed": rows, "tessellation": tess_used,
                                "expert": success, "load_average": load}, indent=2))
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
