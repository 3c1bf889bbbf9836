"""Inference latency of a Diffusion Policy checkpoint per 8-action chunk, by inference setting.

    python benchmarks/dp_latency.py \
        [--ckpt benchmarks/results/downstream/first_pass/dp-demos79-checkpoint] [--scenes 4] \
        [--chunks 15] [--rounds 3] [--out benchmarks/results/downstream/latency.json]

(``benchmarks/policy_latency.py`` is the Tether policy's decision latency, not this.)

1. Rolls the checkpoint out in the simulated world (default settings) on ``--scenes`` scenes and
   keeps every observation pair the policy acted on, so all settings see the same real frames;
   the rollout also gives the world's own CPU-ms per chunk (8 physics/control steps and the two
   camera renders), the other half of the 15 Hz budget.
2. Times ``ChunkPolicy.act`` on every pair for each setting (:class:`InferenceConfig`: eager or
   frozen graphs, 1 or 2 threads, DDIM steps), the settings interleaved pair by pair so they share
   the machine's load; the per-frame cache is cleared before each call, so every call encodes
   both new frames of each camera, as in the rollout. Process CPU-ms (all threads) and wall-ms.
3. Compares actions on the same pairs and the same sampling noise: frozen vs eager, and k DDIM
   steps vs 10; the reference scale is 10 steps with other noise (the policy's own spread).
4. The encoder alone: one call per frame, per observation (its cameras together), per chunk;
   and the sampling alone: eager U-Net, one frozen graph of it, or the default split.

The machine is shared: the load average at start and end is recorded, and CPU time is the number
to compare (wall time includes waiting for the cores). Prints tables and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as the tether CLI: spinning threads cost 10x+ here

import numpy as np
import torch

from tether.learn.config import InferenceConfig
from tether.learn.predictor import ChunkPolicy
from tether.learn.rollout import rollout
from tether.rotations import angle_between
from tether.sim.evaluation import trial_rng
from tether.world import Observation

CKPT = Path("benchmarks/results/downstream/first_pass/dp-demos79-checkpoint")


@dataclass(frozen=True)
class Setting:
    name: str
    inference: InferenceConfig


SETTINGS = (
    Setting("eager, 1 thread (before)", InferenceConfig(threads=1, freeze=False)),
    Setting("eager, 2 threads (before: eval default)", InferenceConfig(threads=2, freeze=False)),
    Setting("frozen, 1 thread (default)", InferenceConfig()),
    Setting("frozen, 2 threads", InferenceConfig(threads=2)),
    Setting("frozen, 1 thread, 5 DDIM steps", InferenceConfig(inference_steps=5)),
)
COMPARE_STEPS = (3, 5, 8)


def cpu_s() -> float:
    return time.process_time()


def capture(ckpt: Path, scenes: int, chunks: int) -> tuple[list[list[Observation]], dict[str, float]]:
    """Observation pairs from default-setting rollouts, and the world's CPU/wall ms per chunk."""
    from tether.sim.world import SimWorld

    policy = ChunkPolicy(ckpt)
    histories: list[list[Observation]] = []
    act = policy.act

    def keep(history):
        histories.append(list(history))
        return act(history)

    policy.act = keep  # type: ignore[method-assign]
    world = SimWorld(cameras=list(policy.cameras))
    world_cpu, world_wall, n = 0.0, 0.0, 0
    try:
        for scene in range(scenes):
            world.truth.reset_scene(trial_rng(777, scene), policy.task)
            c, w = cpu_s(), time.perf_counter()
            res = rollout(world, policy, max_steps=chunks * policy.action_steps)
            world_cpu += cpu_s() - c - sum(res.inference_cpu_ms) / 1e3
            world_wall += time.perf_counter() - w - sum(res.inference_ms) / 1e3
            n += res.chunks
    finally:
        world.close()
    return histories, {"world_cpu_ms_per_chunk": 1e3 * world_cpu / n,
                       "world_wall_ms_per_chunk": 1e3 * world_wall / n, "chunks": n}


def stats(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs)
    return {"median": float(np.median(a)), "p90": float(np.quantile(a, 0.9)), "mean": float(a.mean()),
            "n": int(a.size)}


def time_settings(ckpt: Path, pairs: list[list[Observation]], rounds: int) -> dict[str, Any]:
    """Every setting on every pair, the settings in a fresh random order for each pair (so that
    bursts of load on the shared cores fall on all of them alike)."""
    policies = {s.name: ChunkPolicy(ckpt, s.inference) for s in SETTINGS}
    cpu: dict[str, list[float]] = {s.name: [] for s in SETTINGS}
    wall: dict[str, list[float]] = {s.name: [] for s in SETTINGS}
    order = np.random.default_rng(0)
    for r in range(rounds + 1):  # round 0 warms caches and is not counted
        for i, h in enumerate(pairs):
            for j in order.permutation(len(SETTINGS)):
                s = SETTINGS[j]
                torch.set_num_threads(s.inference.threads or 1)
                p = policies[s.name]
                p.reset(seed=i)
                p.act(h)
                if r:
                    cpu[s.name].append(p.last_cpu_ms)
                    wall[s.name].append(p.last_ms)
    return {s.name: {"inference": asdict(s.inference), "cpu_ms": stats(cpu[s.name]),
                     "wall_ms": stats(wall[s.name])} for s in SETTINGS}


def action_diff(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Over chunks (N, 8, 8): position error (mm), rotation error (deg), gripper disagreements."""
    pos = np.linalg.norm(a[..., :3] - b[..., :3], axis=-1) * 1e3
    qa, qb = a[..., 3:7].reshape(-1, 4), b[..., 3:7].reshape(-1, 4)
    rot = np.degrees([angle_between(x, y) for x, y in zip(qa, qb, strict=True)])
    return {"pos_mm_mean": float(pos.mean()), "pos_mm_p95": float(np.quantile(pos, 0.95)),
            "pos_mm_max": float(pos.max()), "rot_deg_mean": float(np.mean(rot)),
            "rot_deg_max": float(np.max(rot)), "gripper_disagree": float(np.mean(a[..., 7] != b[..., 7]))}


def compare_actions(ckpt: Path, pairs: list[list[Observation]]) -> dict[str, Any]:
    def run(cfg: InferenceConfig, seed_offset: int = 0) -> np.ndarray:
        torch.set_num_threads(cfg.threads or 1)
        p = ChunkPolicy(ckpt, cfg)
        out = []
        for i, h in enumerate(pairs):
            p.reset(seed=i + seed_offset)
            out.append(p.act(h))
        return np.stack(out)

    ref = run(InferenceConfig())
    res = {"frozen vs eager (10 steps, same noise)": action_diff(ref, run(InferenceConfig(freeze=False))),
           "10 steps, other noise (the sampler's own spread)": action_diff(ref, run(InferenceConfig(),
                                                                                   seed_offset=10_000))}
    for k in COMPARE_STEPS:
        res[f"{k} DDIM steps vs 10 (same noise)"] = action_diff(ref, run(InferenceConfig(inference_steps=k)))
    return res


def encoder_batching(ckpt: Path, pairs: list[list[Observation]], rounds: int) -> dict[str, Any]:
    """CPU-ms to encode one chunk's 4 new frames (2 observations x 2 cameras), by batching; the
    ways interleaved pair by pair in random order, as the settings."""
    torch.set_num_threads(1)
    encoders = {}
    for freeze in (False, True):
        policy = ChunkPolicy(ckpt, InferenceConfig(freeze=freeze))
        encoders["frozen" if freeze else "eager"] = policy.model.encoder
    cams = policy.cameras
    # each way: its calls, each call a list of (observation index, camera)
    ways = {"per frame (4 calls)": [[(o, c)] for o in (0, 1) for c in cams],
            "per observation (2 calls)": [[(o, c) for c in cams] for o in (0, 1)],
            "per chunk (1 call)": [[(o, c) for o in (0, 1) for c in cams]]}
    cases = [(e, w) for e in encoders for w in ways]
    times: dict[str, list[float]] = {f"{e}, {w}": [] for e, w in cases}
    order = np.random.default_rng(1)
    for r in range(rounds + 1):
        for h in pairs:
            for j in order.permutation(len(cases)):
                e, w = cases[j]
                calls = [np.stack([h[o].images[c] for o, c in group]) for group in ways[w]]
                c0 = cpu_s()
                for frames in calls:
                    encoders[e].precompute(frames)
                if r:
                    times[f"{e}, {w}"].append(1e3 * (cpu_s() - c0))
    return {k: stats(v) for k, v in times.items()}


def sampling(ckpt: Path, pairs: list[list[Observation]], rounds: int) -> dict[str, Any]:
    """CPU-ms of the 10-step DDIM sampling alone (1 thread), by how the U-Net runs: eager, one frozen
    graph of the whole U-Net per step, or the default (FiLM for all steps first, then a frozen graph
    of the convolutions per step). Conditions from the pairs, interleaved in random order."""
    from tether.learn.encoders import to_tensor
    from tether.learn.frozen import FrozenGraph
    from tether.learn.representation import state_to_proprio

    torch.set_num_threads(1)
    policy = ChunkPolicy(ckpt)
    m = policy.model
    whole = FrozenGraph(m.unet)
    conds = []
    with torch.inference_mode():
        for h in pairs:
            items = np.stack([m.encoder.precompute(np.stack([o.images[c] for c in policy.cameras]))
                              for o in h])
            state = np.stack([o.robot.vector() for o in h])
            proprio = policy.stats.proprio.normalize(state_to_proprio(state))
            conds.append(m.condition(to_tensor(items[None]), torch.from_numpy(proprio[None]).float()))

    def loop(denoise, cond: torch.Tensor) -> None:
        x = torch.randn((1, m.cfg.data.horizon, 10), generator=torch.Generator().manual_seed(0))
        m.sampler.set_timesteps(m.cfg.diffusion.inference_steps)
        for t in m.sampler.timesteps:
            x = m.sampler.step(denoise(x, t, cond), t, x).prev_sample

    ways = {"eager U-Net per step": lambda cond: loop(m.unet, cond),
            "frozen whole U-Net per step": lambda cond: loop(whole, cond),
            "frozen, FiLM of all steps first (default)": lambda cond: m.sample(cond, torch.Generator())}
    names = list(ways)
    times: dict[str, list[float]] = {k: [] for k in names}
    order = np.random.default_rng(2)
    with torch.inference_mode():
        for r in range(rounds + 1):
            for cond in conds:
                for j in order.permutation(len(names)):
                    c0 = cpu_s()
                    ways[names[j]](cond)
                    if r:
                        times[names[j]].append(1e3 * (cpu_s() - c0))
    return {k: stats(v) for k, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", type=Path, default=CKPT)
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--chunks", type=int, default=15, help="policy steps per scene")
    ap.add_argument("--rounds", type=int, default=3, help="timed passes over all pairs per setting")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/downstream/latency.json"))
    args = ap.parse_args()
    load_start = os.getloadavg()
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    torch.set_num_threads(1)
    histories, world = capture(args.ckpt, args.scenes, args.chunks)
    pairs = [h for h in histories if len(h) == 2]
    timing = time_settings(args.ckpt, pairs, args.rounds)
    encoder = encoder_batching(args.ckpt, pairs, args.rounds)
    sampler = sampling(args.ckpt, pairs, args.rounds)
    actions = compare_actions(args.ckpt, pairs)
    load_end = os.getloadavg()

    print(f"\n## ChunkPolicy.act per 8-action chunk, {len(pairs)} observation pairs x {args.rounds} rounds\n")
    print("| setting | CPU ms median | p90 | wall ms median | p90 |\n|---|---|---|---|---|")
    for name, t in timing.items():
        print(f"| {name} | {t['cpu_ms']['median']:.1f} | {t['cpu_ms']['p90']:.1f} | "
              f"{t['wall_ms']['median']:.1f} | {t['wall_ms']['p90']:.1f} |")
    print(f"\nthe world per chunk (8 steps + 2 looks): {world['world_cpu_ms_per_chunk']:.0f} CPU ms, "
          f"{world['world_wall_ms_per_chunk']:.0f} wall ms; real time per chunk at 15 Hz: 533 ms")
    print("\n## Encoding one chunk's 4 new frames (CPU ms, 1 thread)\n")
    print("| way | median | p90 |\n|---|---|---|")
    for name, t in encoder.items():
        print(f"| {name} | {t['median']:.1f} | {t['p90']:.1f} |")
    print("\n## 10 DDIM steps alone (CPU ms, 1 thread)\n\n| U-Net | median | p90 |\n|---|---|---|")
    for name, t in sampler.items():
        print(f"| {name} | {t['median']:.1f} | {t['p90']:.1f} |")
    print("\n## Executed actions vs the default (8 per chunk)\n")
    print("| comparison | pos mm mean | p95 | max | rot deg mean | max | gripper differs |")
    print("|---|---|---|---|---|---|---|")
    for name, d in actions.items():
        print(f"| {name} | {d['pos_mm_mean']:.3f} | {d['pos_mm_p95']:.3f} | {d['pos_mm_max']:.3f} | "
              f"{d['rot_deg_mean']:.3f} | {d['rot_deg_max']:.3f} | {d['gripper_disagree']:.3f} |")
    print(f"\nload average at start {[round(x, 2) for x in load_start]}, "
          f"at end {[round(x, 2) for x in load_end]}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({
        "checkpoint": str(args.ckpt), "measured": started, "machine": {
            "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "torch": torch.__version__, "nice": os.nice(0)},
        "load_average_start": list(load_start), "load_average_end": list(load_end),
        "what": "ChunkPolicy.act on real observation pairs from rollouts (2 cameras 640x480 -> 96x128, "
                "both frames of each camera new per chunk); process CPU ms (all threads) and wall ms",
        "pairs": len(pairs), "rounds": args.rounds, "settings": timing, "world": world,
        "encoder_batching_cpu_ms": encoder, "sampling_cpu_ms": sampler, "action_differences": actions},
        indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
