"""Why the oracle never lifts the strawberry: the grasp it plans, what the fingers touch, pictures.

    python benchmarks/strawberry_study.py --demos runs/demos --out benchmarks/results/strawberry \
        [--trials 5] [--variant strawberry] [--correspondence oracle]

(The ``truth`` backend of the first study is now the oracle itself: it lifts each view from its
own objects.)

For each seeded trial (the same scenes as ``tether eval``) it plans with the given backend, then
reports the planned grasp (the first gripper-closing waypoint) against the fruit's true centre and
size, executes the plan, and logs at the grasp: TCP height, finger opening, whether both fingers
touch the fruit, and how high the fruit got. A close-up of the grasp from the left camera is saved
per trial. Privileged (simulator state): a diagnosis tool, not a policy.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from tether.correspondence.registry import make_matcher
from tether.geometry import project
from tether.policies import NoFeasibleDemoError, PolicyConfig, make_policy
from tether.sim.config import load_config
from tether.sim.evaluation import task_spec, trial_rng
from tether.sim.world import SimWorld
from tether.summary import load_summaries

TASK = "pineapple-table-bowl"


def _crop(img: np.ndarray, uv: np.ndarray, half: int = 70) -> np.ndarray:
    u, v = int(np.clip(uv[0], half, img.shape[1] - half)), int(np.clip(uv[1], half, img.shape[0] - half))
    patch = img[v - half : v + half, u - half : u + half]
    return cv2.resize(patch, (280, 280), interpolation=cv2.INTER_NEAREST)


def study(demos: Path, out: Path, trials: int, variant: str, backend: str, seed: int = 0) -> list[dict]:
    cfg = load_config()
    world = SimWorld(cfg, variant=variant)
    summaries = load_summaries(demos, TASK, limit=10)
    matcher = make_matcher(backend, truth=world.truth)
    runner = make_policy("tether", summaries, matcher=matcher,
                         config=PolicyConfig.for_world(world, task_spec(TASK)))
    fruit = cfg.objects[world.fruit]
    rows, sheets = [], []
    for trial in range(trials):
        world.truth.reset_scene(trial_rng(seed, trial), TASK)
        obs = world.observe()
        f0 = world.truth.object_poses()[world.fruit].position
        try:
            plan = runner.plan(obs)
        except NoFeasibleDemoError as exc:
            rows.append({"trial": trial, "infeasible": str(exc)})
            continue
        a = plan.actions
        close = int(np.flatnonzero(a[:, 7] >= 0.5)[0])
        grasp = a[close, :3]
        row = {"trial": trial, "source_demo": plan.source,
               "fruit_centre": (f0 + [0, 0, fruit.height / 2]).tolist(),
               "planned_grasp": grasp.tolist(),
               "grasp_minus_centre_cm": ((grasp - f0 - [0, 0, fruit.height / 2]) * 100).round(2).tolist()}
        touch, width, tcp_z, fruit_top, shot = [], [], [], [], None
        world.relight()
        for i, act in enumerate(a):
            world.step(act)
            if i >= close:
                touch.append((world.contacts_between(world.fruit, "left_finger"),
                              world.contacts_between(world.fruit, "right_finger")))
                width.append(world.finger_width())
                tcp_z.append(float(world.tcp_pose()[0][2]))
                fruit_top.append(float(world.object_pose(world.fruit).position[2]))
            if i == close + 6:  # the fingers have closed
                img = world.render(["left"])["left"]
                uv, _ = project(world.calibration("left"), world.tcp_pose()[0][None])
                shot = _crop(img, uv[0])
        outcome = world.truth.evaluate(TASK, obs.frame_id)
        ok, reason = outcome.success, outcome.reason
        k = min(6, len(touch) - 1)
        row.update({"success": ok, "reason": reason,
                    "tcp_z_at_close_cm": round(tcp_z[k] * 100, 2),
                    "finger_opening_after_close_cm": round(width[k] * 100, 2),
                    "both_fingers_touch_after_close": bool(touch[k][0] and touch[k][1]),
                    "fingers_touch_ever": [bool(any(t[0] for t in touch)), bool(any(t[1] for t in touch))],
                    "fruit_max_lift_cm": round((max(fruit_top) - f0[2]) * 100, 2)})
        rows.append(row)
        if shot is not None:
            sheets.append(cv2.putText(shot.copy(), f"trial {trial} {'ok' if ok else 'fail'}", (6, 20),
                                      cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2))
        print(json.dumps(row), flush=True)
    world.close()
    out.mkdir(parents=True, exist_ok=True)
    if sheets:
        sheet = cv2.cvtColor(np.hstack(sheets), cv2.COLOR_RGB2BGR)
        cv2.imwrite(str(out / f"grasps_{variant}_{backend}.png"), sheet)
    (out / f"trials_{variant}_{backend}.json").write_text(json.dumps(rows, indent=1))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/strawberry"))
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--variant", default="strawberry")
    ap.add_argument("--correspondence", default="oracle")
    args = ap.parse_args()
    study(args.demos, args.out, args.trials, args.variant, args.correspondence)


if __name__ == "__main__":
    main()
