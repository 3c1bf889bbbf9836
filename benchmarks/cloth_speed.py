"""Why the wiping tool is a sponge: simulator speed of the wipe scene with a cloth instead.

    python benchmarks/cloth_speed.py --out runs/bench [--steps 150] [--grid 8]

The paper wipes with a cloth. A cloth in MuJoCo is a flex (a 2-D ``flexcomp`` grid, here
``grid x grid`` vertices over 15 cm, edges as equality constraints); this times 15 Hz control
steps (30 physics sub-steps each, the arm holding still) of the wipe scene with its sponge, and of
the same scene with a cloth laid on the table beside it, without cameras and with 2 cameras at
320x240. Writes ``cloth_speed.json`` with the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np

from tether.sim.challenge.config import scene_for
from tether.sim.scene import build_mjcf
from tether.sim.world import SimWorld


def cloth_xml(grid: int) -> str:
    step = 0.15 / (grid - 1)
    return (f'<flexcomp name="cloth" type="grid" count="{grid} {grid} 1" '
            f'spacing="{step:.4f} {step:.4f} 0.01" pos="0.40 0.10 0.01" radius="0.003" dim="2" mass="0.05">'
            f'<contact condim="3" solref="0.01 1" selfcollide="none"/>'
            f'<edge equality="true" damping="0.01"/></flexcomp>')


def time_steps(model: mujoco.MjModel, cams: list[str], steps: int, substeps: int) -> float:
    """x real time of ``steps`` control steps (physics + rendering ``cams``)."""
    data = mujoco.MjData(model)
    renderers = [mujoco.Renderer(model, 240, 320) for _ in cams]
    mujoco.mj_forward(model, data)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data, nstep=substeps)
        for r, c in zip(renderers, cams, strict=True):
            r.update_scene(data, camera=c)
            r.render()
    wall = time.perf_counter() - t0
    for r in renderers:
        r.close()
    return steps * substeps * model.opt.timestep / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("runs/bench"))
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--grid", type=int, default=8)
    args = ap.parse_args()
    cfg = scene_for("wipe-board")
    cams = {n: replace(c, width=320, height=240) for n, c in cfg.cameras.items()}
    cfg = replace(cfg, cameras=cams)
    with SimWorld(cfg, render=False, cameras=[]) as w:  # a settled scene to start from
        w.truth.reset_scene(np.random.default_rng(0), "wipe-board")
    base = build_mjcf(cfg)
    models = {"sponge": base, f"sponge + cloth {args.grid}x{args.grid}":
              base.replace("</worldbody>", cloth_xml(args.grid) + "</worldbody>")}
    load_before = os.getloadavg()
    rows = []
    for name, xml in models.items():
        model = mujoco.MjModel.from_xml_string(xml)
        for c in ([], ["left", "right"]):
            x = time_steps(model, c, args.steps, cfg.physics_substeps)
            rows.append({"scene": name, "cameras": len(c), "x_real_time": round(x, 2)})
            print(f"{name:24s} cameras {len(c)}: {x:.2f}x real time", flush=True)
    load = {"before": load_before, "after": os.getloadavg(), "cpus": os.cpu_count()}
    print(f"load average before {load_before[0]:.1f}, after {load['after'][0]:.1f} on {load['cpus']} CPUs")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "cloth_speed.json"
    path.write_text(json.dumps({"rows": rows, "grid": args.grid, "load_average": load}, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
