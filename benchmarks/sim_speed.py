"""Simulator speed (x real time) by camera count and resolution, and scripted-expert success.

    python benchmarks/sim_speed.py --out runs/bench [--seeds 20] [--speed-steps 300]

Speed counts everything a recording step does except video encoding: IK, physics sub-steps and
rendering every camera. Success comes from the simulator's task predicates.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from tether.sim import tasks
from tether.sim.config import load_config
from tether.sim.expert import ScriptedExpert
from tether.sim.layout import sample_layout
from tether.sim.world import SimWorld


def speed(num_cams: int, width: int, height: int, steps: int) -> float:
    cfg = load_config()
    cams = {n: replace(c, width=width, height=height) for n, c in cfg.cameras.items()}
    names = ["left", "right", "wrist"][:num_cams]
    world = SimWorld(replace(cfg, cameras=cams), cameras=names)
    rng = np.random.default_rng(0)
    done, wall = 0, 0.0
    while done < steps:
        world.reset(sample_layout(world, rng, "pineapple-table-bowl"))
        plan = ScriptedExpert(world, rng).plan("pineapple-table-bowl")
        t0 = time.perf_counter()
        for a in plan[: steps - done]:
            world.step(a)
            if names:
                world.render()
        wall += time.perf_counter() - t0
        done += min(len(plan), steps - done)
    world.close()
    return done * world.dt / wall


def expert_success(seeds: int) -> dict[str, dict[str, float]]:
    world = SimWorld(render=False, cameras=[])
    out = {}
    for task in tasks.TASK_NAMES:
        wins, fails = 0, []
        for seed in range(seeds):
            rng = np.random.default_rng(seed)
            world.reset(sample_layout(world, rng, task))
            start = world.truth.snapshot()
            world.execute(ScriptedExpert(world, rng).plan(task))
            outcome = world.truth.evaluate(task, start)
            ok, reason = outcome.success, outcome.reason
            wins += ok
            if not ok:
                fails.append(f"seed {seed}: {reason}")
        out[task] = {"successes": wins, "trials": seeds, "rate": wins / seeds, "failures": fails}
    world.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("runs/bench"))
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--speed-steps", type=int, default=300)
    args = ap.parse_args()
    rows = []
    for w, h in ((320, 240), (640, 480)):
        for n in (0, 2, 3):
            if n == 0 and w == 640:
                continue
            rows.append({"cameras": n, "resolution": f"{w}x{h}",
                         "x_real_time": round(speed(n, w, h, args.speed_steps), 2)})
    success = expert_success(args.seeds)
    print("\n## Simulator speed (15 Hz control, 30 physics sub-steps, IK each step)\n")
    print("| cameras | resolution | x real time |\n|---|---|---|")
    for r in rows:
        res = r["resolution"] if r["cameras"] else "-"
        print(f"| {r['cameras']} | {res} | {r['x_real_time']:.1f} |")
    print(f"\n## Scripted expert success ({args.seeds} seeds, simulator predicates)\n")
    print("| task | successes | rate |\n|---|---|---|")
    for t, s in success.items():
        print(f"| {t} | {s['successes']}/{s['trials']} | {s['rate']:.2f} |")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "sim_speed.json"
    path.write_text(json.dumps({"speed": rows, "expert": success}, indent=2))
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
