"""Scoring a trained Diffusion Policy in the simulated world: seeded trial scenes, closed-loop
rollouts through the World interface, success only from the simulator's predicates.

Trial scenes come from :func:`tether.sim.evaluation.trial_rng` (the seeds the Tether policy's own
evaluation uses, salted apart from the demo recorder's), and every trial's starting layout is
checked against the starting layouts of the checkpoint's training episodes: a trial that
reproduces one is an error, so no policy is scored on a scene it trained on. A rollout stops at
its step limit or at the first policy step after which the task's predicate holds (the object is
placed, released and at rest), the rule robomimic-style evaluations use.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tether.data import EpisodeDataset
from tether.errors import TetherError
from tether.learn.checkpoint import load_episodes
from tether.learn.config import InferenceConfig
from tether.learn.predictor import ChunkPolicy
from tether.learn.rollout import RolloutResult, rollout, rollout_video_frames
from tether.sim.challenge.config import scene_for
from tether.sim.config import SceneConfig, load_config
from tether.sim.evaluation import trial_noise_seed, trial_rng
from tether.sim.tasks import get_task, instruction
from tether.sim.world import SimWorld
from tether.world import Recording, World

LAYOUTS_FILE = "sim_training_layouts.json"
LAYOUT_TOLERANCE = 1e-4  # m: a trial object this close to a training episode's start is the same scene


@dataclass
class DPTrial:
    trial: int
    success: bool
    reason: str
    steps: int
    chunks: int
    stopped: str
    mean_step_ms: float  # wall ms per policy step (one chunk of action_steps actions)
    mean_step_cpu_ms: float
    clipped: int


@dataclass
class DPEvalResult:
    task: str
    checkpoint: str
    trials: int
    seed: int
    max_steps: int
    successes: int = 0
    results: list[DPTrial] = field(default_factory=list)

    @property
    def success_rate(self) -> float:
        return self.successes / self.trials if self.trials else 0.0

    @property
    def mean_step_ms(self) -> float:
        ms = [r.mean_step_ms for r in self.results if r.chunks]
        return float(np.mean(ms)) if ms else 0.0

    def summary(self) -> dict[str, Any]:
        """The CLI's ``--json`` line (keys fixed by issue 11)."""
        return {"task": self.task, "policy": "diffusion", "checkpoint": self.checkpoint,
                "trials": self.trials, "successes": self.successes, "success_rate": self.success_rate,
                "mean_step_ms": self.mean_step_ms}

    def to_dict(self) -> dict[str, Any]:
        cpu = [r.mean_step_cpu_ms for r in self.results if r.chunks]
        return {**self.summary(), "seed": self.seed, "max_steps": self.max_steps,
                "mean_step_cpu_ms": float(np.mean(cpu)) if cpu else 0.0,
                "results": [asdict(r) for r in self.results]}


def training_layouts(ckpt: str | Path) -> list[dict[str, np.ndarray]]:
    """Starting object positions of the checkpoint's training episodes (sim metadata).

    Read from the training datasets and kept beside the checkpoint in :data:`LAYOUTS_FILE`, so a
    checkpoint copied without its data is still checked. Without either, a warning: the trial
    seeds are then only salted apart from the demo recorder's (``TRIAL_SALT``).
    """
    cached = Path(ckpt) / LAYOUTS_FILE
    if cached.is_file():
        return [{n: np.asarray(p, float) for n, p in lay.items()} for lay in json.loads(cached.read_text())]
    by_root: dict[str, list[int]] = {}
    for ref in load_episodes(Path(ckpt)):
        by_root.setdefault(ref.dataset, []).append(ref.index)
    layouts = []
    for root, wanted in by_root.items():
        if not (Path(root) / "meta" / "info.json").is_file():
            warnings.warn(f"{ckpt}: training data {root} is not here, so trial scenes are not checked "
                          f"against its episodes' scenes", stacklevel=2)
            return []
        metas = {m["index"]: m for m in EpisodeDataset.open(root).episodes_meta()}
        for i in wanted:
            objs = (metas.get(i, {}).get("metadata") or {}).get("initial_objects") or {}
            if objs:
                layouts.append({n: np.asarray(o["position"], float) for n, o in objs.items()})
    cached.write_text(json.dumps([{n: p.tolist() for n, p in lay.items()} for lay in layouts]) + "\n")
    return layouts


def seen_in_training(world: SimWorld, layouts: Sequence[dict[str, np.ndarray]]) -> bool:
    now = {n: p.position for n, p in world.truth.object_poses().items()}
    for lay in layouts:
        shared = set(lay) & set(now)
        if shared and all(np.linalg.norm(lay[n] - now[n]) < LAYOUT_TOLERANCE for n in shared):
            return True
    return False


def save_rollout_video(path: Path, result: RolloutResult, fps: int) -> Path | None:
    from tether.viz import image_grid

    frames = rollout_video_frames(result)
    if not frames:
        return None
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True, exist_ok=True)
    n = len(next(iter(frames.values())))
    with imageio.get_writer(path, fps=fps, codec="libx264", quality=8, macro_block_size=2) as writer:
        for t in range(n):
            frame = image_grid({c: f[t] for c, f in frames.items()}, 240)
            writer.append_data(frame[:, : frame.shape[1] - frame.shape[1] % 2])
    return path


def evaluate_checkpoint(
    ckpt: str | Path,
    task: str,
    *,
    trials: int = 20,
    seed: int = 0,
    max_steps: int | None = None,
    config: SceneConfig | str | Path | None = None,
    video_dir: str | Path | None = None,
    progress: Callable[[DPTrial], None] | None = None,
    policy: ChunkPolicy | None = None,
    inference: InferenceConfig | None = None,
) -> DPEvalResult:
    """Run ``trials`` seeded closed-loop rollouts of the checkpoint and count the predicates' successes."""
    get_task(task)
    policy = policy or ChunkPolicy(ckpt, inference, seed=seed)
    if policy.task != task:
        raise TetherError(f"{ckpt} was trained for {policy.task!r}, not {task!r}")
    refs = load_episodes(Path(ckpt))
    limit = max_steps or int(1.5 * max(r.length for r in refs))
    layouts = training_layouts(ckpt)
    sim = SimWorld(scene_for(task, config if isinstance(config, SceneConfig) else load_config(config)))
    try:
        missing = [c for c in policy.cameras if c not in sim.camera_names]
        if missing:
            raise TetherError(f"{ckpt} needs camera(s) {missing}; the world has {sim.camera_names}")
        world: World = sim  # the policy sees only the World interface; the harness holds the truth
        truth = sim.truth
        result = DPEvalResult(task, str(ckpt), trials, seed, limit)
        for trial in range(trials):
            truth.reset_scene(trial_rng(seed, trial), task)
            # the trial's camera noise and light from its own seed (as the Tether policy's trials):
            # each trial reproduces alone, whatever ran before it
            sim.seed_noise(trial_noise_seed(seed, trial))
            if seen_in_training(sim, layouts):
                raise TetherError(f"trial {trial} (seed {seed}) starts from a training episode's scene")
            start = truth.snapshot()
            record = (Recording(task, instruction(task, sim), {"trial": trial, "seed": seed})
                      if video_dir else None)
            policy.reset(seed=seed * 100_003 + trial)
            res = rollout(world, policy, max_steps=limit, record=record,
                          done=lambda start=start: truth.evaluate(task, start).success)
            outcome = truth.evaluate(task, start)
            ok, reason = outcome.success, outcome.reason
            t = DPTrial(trial, ok, reason, res.steps, res.chunks, res.stopped, res.mean_inference_ms,
                        float(np.mean(res.inference_cpu_ms)) if res.inference_cpu_ms else 0.0, res.clipped)
            if video_dir is not None:
                save_rollout_video(Path(video_dir) / f"trial-{trial:03d}.mp4", res, policy.fps)
            result.results.append(t)
            result.successes += int(ok)
            if progress is not None:
                progress(t)
        return result
    finally:
        sim.close()


def write_log(path: Path, result: DPEvalResult) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result.to_dict(), indent=2) + "\n")
