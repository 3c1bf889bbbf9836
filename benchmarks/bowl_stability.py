"""How far off-centre a fruit can be set down in the container before it falls over.

    python benchmarks/bowl_stability.py --out runs/bench [--trials 12] [--shape 0.05:0.085 ...]

Play's remaining interventions on scene v2 were a pineapple put in the bowl that then fell onto
its side (a warped place lands 2-4 cm from the bowl's centre). This drops the scene's fruit, upright
with a few degrees of random tilt and any yaw, from the expert's release height (1.5 cm above the
floor) at growing distances from the container's axis, lets it settle for 2 s and counts how often
it ends lying (the simulator's ``tasks.lying``). ``--shape FLOOR:RIM`` adds container radii to
compare with the scene's own.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from tether.sim import tasks
from tether.sim.config import SceneConfig, load_config
from tether.sim.world import SimWorld

RELEASE_DROP = 0.015  # the scripted expert opens the gripper this far above the floor
SETTLE_S = 2.0
BOWL_XY = np.array([0.46, -0.28])


def with_shape(cfg: SceneConfig, floor: float, rim: float) -> SceneConfig:
    objs = dict(cfg.objects)
    objs[cfg.container] = replace(objs[cfg.container], bottom_radius=floor, radius=rim)
    return replace(cfg, objects=objs)


def drop_trials(cfg: SceneConfig, offset: float, trials: int, seed: int) -> tuple[int, float]:
    """(how many of ``trials`` drops at ``offset`` m from the axis ended lying, median tilt deg)."""
    rng = np.random.default_rng([seed, int(round(offset * 1000))])
    world = SimWorld(cfg, render=False, cameras=[])
    lying, tilts = 0, []
    for _ in range(trials):
        world.reset({cfg.container: (np.r_[BOWL_XY, 0.0], 0.0), cfg.fruit: (np.array([0.46, 0.1, 0.0]), 0.0)})
        a = rng.uniform(0, 2 * np.pi)
        xy = BOWL_XY + offset * np.array([np.cos(a), np.sin(a)])
        pos = np.r_[xy, world.container_floor_z() + RELEASE_DROP]
        tilt = rng.normal(0.0, np.radians(5.0), 2)
        quat = Rotation.from_euler("xyz", [*tilt, rng.uniform(-np.pi, np.pi)]).as_quat(scalar_first=True)
        world.set_object_pose(cfg.fruit, pos, quat=quat)
        for _ in range(int(SETTLE_S * cfg.control_hz)):
            world._physics()
        tilts.append(float(np.degrees(np.arccos(np.clip(world.object_pose(cfg.fruit).up[2], -1, 1)))))
        lying += tasks.lying(world, cfg.fruit)
    world.close()
    return lying, float(np.median(tilts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("runs/bench"))
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--offsets", type=float, nargs="+", default=[0.0, 0.02, 0.03, 0.04, 0.05, 0.06])
    ap.add_argument("--shape", nargs="*", default=["0.05:0.085"], help="FLOOR:RIM radii (m) to compare")
    args = ap.parse_args()

    base = load_config()
    own = base.objects[base.container]
    shapes = [("scene", own.bottom_radius, own.radius)]
    for s in args.shape:
        try:
            floor, rim = (float(v) for v in s.split(":"))
        except ValueError:
            raise SystemExit(f"--shape {s!r}: expected FLOOR:RIM in metres, e.g. 0.05:0.085") from None
        shapes.append((s, floor, rim))

    rows = []
    print(f"{base.fruit} dropped {RELEASE_DROP * 100:.1f} cm above the {base.container}'s floor, "
          f"{args.trials} trials per cell: lying / trials (median tilt deg)")
    head = " ".join(f"{o * 100:>9.1f}cm" for o in args.offsets)
    print(f"{'container':>16} {'floor':>6} {'rim':>6} | {head}")
    for name, floor, rim in shapes:
        cfg = with_shape(base, floor, rim)
        cells = []
        for off in args.offsets:
            n_lying, tilt = drop_trials(cfg, off, args.trials, args.seed)
            cells.append({"offset": off, "lying": n_lying, "trials": args.trials, "median_tilt_deg": tilt})
        rows.append({"container": name, "floor_radius": floor, "rim_radius": rim, "cells": cells})
        print(f"{name:>16} {floor:6.3f} {rim:6.3f} | "
              + " ".join(f"{c['lying']:>3}/{c['trials']:<2}({c['median_tilt_deg']:3.0f})" for c in cells))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bowl_stability.json"
    path.write_text(json.dumps({"fruit": base.fruit, "container": base.container, "drop_m": RELEASE_DROP,
                                "settle_s": SETTLE_S, "rows": rows}, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
