"""Why does a Diffusion Policy checkpoint fail? Three checks that separate training from execution.

    python benchmarks/dp_diagnose.py --ckpt runs/downstream/work/pineapple-table-bowl/dp-play-... \
        [--episodes 20] [--windows 256] [--rollout-seed 0] [--out benchmarks/results/downstream/diagnose.json]

1. **Denoising by diffusion step** on the checkpoint's own training windows: the noise-prediction
   error and the implied clean-chunk error (positions, normalised units) at fixed steps, with the
   true observation condition, a shuffled one and a zero one. A policy that reads its observations
   has a much lower error with the true condition at high noise levels, where the noisy chunk
   itself carries little.
2. **Open-loop samples** (DDIM, as at inference) on training windows: mean / 90th percentile
   position error of the executed part of each chunk against the recorded actions, in mm, and
   how far consecutive executed actions jump.
3. **One closed-loop rollout** in the simulated world (a trial scene, ``trial_rng(seed, 0)``): per
   chunk, the commanded positions and the measured TCP, so a policy that does not track (or a world
   that lets the arm be thrown) shows.

4. **Does the observation encoding know where the object is?** A ridge probe (leave-one-out over
   the training episodes) from each episode's first observation to the moved object's starting
   (x, y), on the trained head's features and on the raw frozen maps, beside predicting the mean.

Prints a table per check and writes them all to ``--out``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tether.learn import checkpoint as ck
from tether.learn.config import InferenceConfig
from tether.learn.predictor import ChunkPolicy
from tether.learn.windows import TrainingData

STEPS = (1, 10, 30, 50, 70, 90)


def denoising(policy: ChunkPolicy, batch: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    m = policy.model
    items = torch.from_numpy(batch["items"].astype(np.float32))
    proprio, action = torch.from_numpy(batch["proprio"]), torch.from_numpy(batch["action"])
    sched = m.noise_scheduler
    rows = []
    with torch.no_grad():
        cond = m.condition(items, proprio)
        order = torch.randperm(len(cond), generator=torch.Generator().manual_seed(0))
        conds = {"true": cond, "shuffled": cond[order], "zero": torch.zeros_like(cond)}
        for t in STEPS:
            steps = torch.full((len(action),), t)
            noise = torch.randn(action.shape, generator=torch.Generator().manual_seed(t))
            noisy = sched.add_noise(action, noise, steps)
            a = sched.alphas_cumprod[t]
            row: dict[str, Any] = {"step": t}
            for name, c in conds.items():
                pred = m.unet(noisy, steps, c)
                x0 = (noisy - (1 - a).sqrt() * pred) / a.sqrt()
                row[f"eps_mse_{name}"] = float(((pred - noise) ** 2).mean())
                row[f"x0_pos_err_{name}"] = float((x0 - action)[..., :3].abs().mean())
            rows.append(row)
    return rows


def open_loop(policy: ChunkPolicy, batch: dict[str, np.ndarray]) -> dict[str, float]:
    m, first, n = policy.model, policy.obs_steps - 1, policy.action_steps
    with torch.no_grad():
        items = torch.from_numpy(batch["items"].astype(np.float32))
        cond = m.condition(items, torch.from_numpy(batch["proprio"]))
        pred = m.sample(cond, torch.Generator().manual_seed(0)).numpy()
    un = policy.stats.action.unnormalize
    p = np.stack([un(x) for x in pred])[:, first : first + n, :3]
    t = np.stack([un(x) for x in batch["action"]])[:, first : first + n, :3]
    err = np.linalg.norm(p - t, axis=-1) * 1000
    jump_p = np.linalg.norm(np.diff(p, axis=1), axis=-1) * 1000
    jump_t = np.linalg.norm(np.diff(t, axis=1), axis=-1) * 1000
    return {"pos_err_mm_mean": float(err.mean()), "pos_err_mm_p90": float(np.percentile(err, 90)),
            "step_mm_predicted_p90": float(np.percentile(jump_p, 90)),
            "step_mm_recorded_p90": float(np.percentile(jump_t, 90))}


def closed_loop(policy: ChunkPolicy, task: str, seed: int, chunks: int) -> list[dict[str, Any]]:
    """The evaluation's own rollout (:func:`tether.learn.rollout.rollout`), recorded: each chunk runs
    as two pieces (all but its last action, then the last), and each piece's episode holds the
    commanded actions and the measured robot state."""
    from tether.episode import STATE_NAMES
    from tether.learn.rollout import rollout
    from tether.rotations import quat_to_matrix
    from tether.sim.evaluation import trial_noise_seed, trial_rng
    from tether.sim.world import SimWorld
    from tether.world import Recording

    tcp = slice(STATE_NAMES.index("tcp_x"), STATE_NAMES.index("tcp_z") + 1)
    obj = task.split("-")[0]
    world = SimWorld()
    seen: list[np.ndarray] = []  # the moved object's position after each chunk (the harness's truth)

    def after_chunk() -> bool:
        seen.append(world.truth.object_poses()[obj].position.copy())
        return False

    try:
        world.truth.reset_scene(trial_rng(seed, 0), task)
        world.seed_noise(trial_noise_seed(seed, 0))  # as the evaluation's trial 0
        start = world.truth.object_poses()[obj].position.copy()
        res = rollout(world, policy, max_steps=chunks * policy.action_steps, record=Recording(task, task),
                      done=after_chunk)
    finally:
        world.close()
    rows = []
    for k in range(len(res.episodes) // 2):
        head, last = res.episodes[2 * k], res.episodes[2 * k + 1]
        # each piece's episode ends with its hold row: the chunk's actions are the rows before it
        commanded = np.concatenate([head.actions[:-1], last.actions[:-1]])
        measured = last.state[-1, tcp]
        # how far each commanded gripper axis tilts from pointing straight down
        down = quat_to_matrix(commanded[:, 3:7])[:, :, 2] @ np.array([0.0, 0.0, -1.0])
        tilt = np.degrees(np.arccos(np.clip(down, -1.0, 1.0)))
        where = seen[k] if k < len(seen) else start
        rows.append({"chunk": k, "commanded_first": commanded[0, :3].round(3).tolist(),
                     "commanded_last": commanded[-1, :3].round(3).tolist(),
                     "measured_tcp": measured.round(3).tolist(),
                     "tracking_mm": float(np.linalg.norm(measured - commanded[-1, :3]) * 1000),
                     "tilt_deg_max": float(tilt.max()),
                     "object": obj, "object_xyz": where.round(3).tolist(),
                     "object_moved_mm": float(np.linalg.norm(where - start) * 1000),
                     "tcp_to_object_xy_mm": float(np.linalg.norm(measured[:2] - where[:2]) * 1000),
                     "gripper": commanded[:, 7].round().astype(int).tolist()})
    return rows


def print_closed_loop(rows: list[dict[str, Any]]) -> None:
    print("\n| chunk | commanded first -> last | measured TCP | tracking mm | tilt deg (max) "
          "| object (moved mm) | TCP to object, xy mm | gripper |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['chunk']} | {r['commanded_first']} -> {r['commanded_last']} | {r['measured_tcp']} | "
              f"{r['tracking_mm']:.0f} | {r['tilt_deg_max']:.1f} | {r['object_xyz']} "
              f"({r['object_moved_mm']:.0f}) | {r['tcp_to_object_xy_mm']:.0f} | "
              f"{''.join(map(str, r['gripper']))} |")


def _ridge_loo(x: np.ndarray, y: np.ndarray, lam: float) -> float:
    """Mean leave-one-out error (m) of ridge regression, solved in the dual (few samples, many features)."""
    errs = []
    for i in range(len(x)):
        keep = np.arange(len(x)) != i
        mu, sd = x[keep].mean(0), x[keep].std(0) + 1e-3
        a, ym = (x[keep] - mu) / sd, y[keep].mean(0)
        alpha = np.linalg.solve(a @ a.T + lam * np.eye(len(a)), y[keep] - ym)
        errs.append(float(np.linalg.norm(((x[i] - mu) / sd) @ a.T @ alpha + ym - y[i])))
    return float(np.mean(errs))


def probe(policy: ChunkPolicy, data: TrainingData, obj: str) -> dict[str, float]:
    from tether.data import EpisodeDataset

    metas: dict[tuple[str, int], dict[str, Any]] = {}
    for root in {r.dataset for r in data.refs}:
        metas.update({(root, int(m["index"])): m for m in EpisodeDataset.open(root).episodes_meta()})
    head, raw, target = [], [], []
    with torch.no_grad():
        for e, ref in enumerate(data.refs):
            first = [np.asarray(cam[0:1], np.float32) for cam in data.items[e]]
            feats = [policy.model.obs_head(torch.from_numpy(f)).numpy()[0] for f in first]
            head.append(np.concatenate(feats))
            raw.append(np.concatenate([f.ravel() for f in first]))
            target.append(metas[(ref.dataset, ref.index)]["metadata"]["initial_objects"][obj]["position"][:2])
    y = np.asarray(target)
    out = {"object": obj, "episodes": len(y),
           "mean_predictor_mm": float(np.linalg.norm(y - y.mean(0), axis=1).mean() * 1000)}
    for name, x in (("head", np.asarray(head)), ("raw_maps", np.asarray(raw))):
        out[f"{name}_mm"] = min(_ridge_loo(x, y, lam) for lam in (1.0, 10.0, 100.0, 1000.0)) * 1000
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", type=Path, required=True)
    ap.add_argument("--episodes", type=int, default=20, help="training episodes the windows come from")
    ap.add_argument("--windows", type=int, default=256)
    ap.add_argument("--rollout-seed", type=int, default=0)
    ap.add_argument("--chunks", type=int, default=12)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--probe-object", default=None,
                    help="object whose start the probe predicts (default: the task name's first word)")
    ap.add_argument("--probe-episodes", type=int, default=80)
    ap.add_argument("--only", choices=("all", "closed-loop"), default="all",
                    help="closed-loop: only check 3, which needs no training data (a copied checkpoint)")
    args = ap.parse_args()
    policy = ChunkPolicy(args.ckpt, InferenceConfig(freeze=False))
    policy.model.eval()
    if args.only == "closed-loop":
        cl = closed_loop(policy, policy.task, args.rollout_seed, args.chunks)
        print_closed_loop(cl)
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps({"checkpoint": str(args.ckpt), "task": policy.task,
                                            "closed_loop": cl}, indent=2) + "\n")
        return
    refs = ck.load_episodes(args.ckpt)[: args.episodes]
    data = TrainingData(refs, policy.config.data, policy.model.encoder, policy.stats)
    batch = data.sample(args.windows, np.random.default_rng(1))
    den = denoising(policy, batch)
    print("| diffusion step | eps MSE (true / shuffled / zero cond) "
          "| clean-chunk position error, normalised |")
    print("|---|---|---|")
    for r in den:
        eps = " / ".join(f"{r[f'eps_mse_{c}']:.4f}" for c in ("true", "shuffled", "zero"))
        x0 = " / ".join(f"{r[f'x0_pos_err_{c}']:.3f}" for c in ("true", "shuffled", "zero"))
        print(f"| {r['step']} | {eps} | {x0} |")
    ol = open_loop(policy, batch)
    print(f"\nopen loop on training windows: position error {ol['pos_err_mm_mean']:.1f} mm mean, "
          f"{ol['pos_err_mm_p90']:.1f} p90; step between executed actions p90 "
          f"{ol['step_mm_predicted_p90']:.1f} mm (recorded {ol['step_mm_recorded_p90']:.1f})")
    pdata = TrainingData(ck.load_episodes(args.ckpt)[: args.probe_episodes], policy.config.data,
                         policy.model.encoder, policy.stats)
    pr = probe(policy, pdata, args.probe_object or policy.task.split("-")[0])
    print(f"\nprobe of the {pr['object']}'s start (x, y), leave-one-out over {pr['episodes']} episodes: "
          f"trained head {pr['head_mm']:.1f} mm, raw frozen maps {pr['raw_maps_mm']:.1f} mm, "
          f"the mean {pr['mean_predictor_mm']:.1f} mm")
    cl = closed_loop(policy, policy.task, args.rollout_seed, args.chunks)
    print_closed_loop(cl)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        report = {"checkpoint": str(args.ckpt), "task": policy.task, "episodes": len(refs),
                  "windows": args.windows, "denoising": den, "open_loop": ol, "probe": pr,
                  "closed_loop": cl}
        args.out.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
