"""Training a Diffusion Policy from LeRobot v3 datasets, resumable after a kill.

``train(data, out, policy_cfg, train_cfg)`` selects the task's episodes once (saved in the
checkpoint, so a dataset that keeps growing, like a play run's, does not change a run midway),
caches per-frame encoder inputs beside each dataset, then runs AdamW with a cosine schedule after
a linear warm-up and keeps an exponential moving average (EMA) of the weights, which is what the
checkpoint's ``model.safetensors`` holds. Every ``checkpoint_every`` steps it writes the EMA
weights, ``progress.json`` and a resume point; calling ``train`` again on the same folder with
the same settings continues from there (random states included, so a resumed run draws the same
batches as an uninterrupted one).

``init`` warm-starts a new run from a finished checkpoint of the same policy config: its EMA
weights start both the trained and the averaged weights, its normalisation stats are kept, and
the optimiser and schedule start afresh (a cosine schedule with one warm restart, when the data
are the same; a retraining on a grown play dataset, when they are not).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from tether.learn import checkpoint as ck
from tether.learn.config import PolicyConfig, TrainConfig
from tether.learn.encoders import to_tensor
from tether.learn.errors import LearnError
from tether.learn.policy import DiffusionPolicy
from tether.learn.windows import TrainingData, select_episodes

# settings a resumed run may change without changing what it computes
_RESUMABLE_CHANGES = {"checkpoint_every", "threads", "device"}


@dataclass(frozen=True)
class TrainResult:
    checkpoint: str
    task: str
    encoder: str
    steps: int  # reached (the schedule's length is in the checkpoint's config)
    episodes: int
    frames: int
    final_loss: float
    cpu_s: float  # process CPU seconds spent training, over all resumes (encoder caching excluded)
    wall_s: float
    cache_cpu_s: float  # CPU seconds this call spent on the per-frame cache (video decoding included)
    resumed_from: int  # step the run picked up at (0: a fresh start)
    parameters: int  # trained parameters

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _cpu_with_children() -> float:
    """CPU seconds of this process and its waited-for children (the ffmpeg that decodes videos)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def lr_factor(step: int, cfg: TrainConfig) -> float:
    """Linear warm-up, then cosine decay to zero at ``cfg.steps``."""
    if step < cfg.warmup_steps:
        return (step + 1) / cfg.warmup_steps
    progress = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
    return 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))


def ema_decay(step: int, cfg: TrainConfig) -> float:
    """Low early (the EMA follows fast-changing weights), ``cfg.ema_decay`` later."""
    return min(cfg.ema_decay, (1.0 + step) / (10.0 + step))


def _diff(saved: Any, given: Any, prefix: str) -> list[str]:
    a, b = asdict(saved), asdict(given)
    return [f"{prefix}.{k} (saved {a[k]!r}, given {b[k]!r})" for k in a if a[k] != b[k]]


def _check_same_run(out: Path, policy_cfg: PolicyConfig, train_cfg: TrainConfig,
                    data: Sequence[str | Path], init: Path | None) -> dict[str, Any]:
    saved_p, saved_t, meta = ck.load_config(out)
    diffs = [d for d in _diff(saved_p, policy_cfg, "policy") if d]
    diffs += [d for d in _diff(saved_t, train_cfg, "train") if d.split(" ")[0][6:] not in _RESUMABLE_CHANGES]
    if meta.get("init", {}).get("checkpoint") != (None if init is None else str(init.resolve())):
        diffs.append(f"init (saved {meta.get('init', {}).get('checkpoint')!r}, given {init!r})")
    saved_roots = sorted(meta.get("data", []))
    given_roots = sorted(str(Path(d).resolve()) for d in data)
    if saved_roots != given_roots:
        diffs.append(f"data (saved {saved_roots}, given {given_roots})")
    if diffs:
        raise LearnError(f"{out} holds a run with other settings: " + "; ".join(diffs)
                         + ". Resume with the same settings, or train into a new --out folder")
    return meta


def _load_init(init: Path, policy_cfg: PolicyConfig) -> tuple[ck.Stats, dict[str, Any]]:
    """A finished checkpoint's stats and a record of it, for a warm start (its weights are
    loaded once the model is built)."""
    saved_p, _, meta = ck.load_config(init)
    diffs = _diff(saved_p, policy_cfg, "policy")
    if diffs:
        raise LearnError(f"--init {init} was trained with another policy config: " + "; ".join(diffs))
    prog = ck.read_json(init / ck.PROGRESS, "the --init checkpoint's progress")
    if not prog.get("done"):
        raise LearnError(f"--init {init} has not finished training (step {prog.get('step')} of "
                         f"{prog.get('steps')}); finish it first")
    record = {"checkpoint": str(init.resolve()), "steps": int(prog["step"]), "cpu_s": float(prog["cpu_s"]),
              "wall_s": float(prog["wall_s"]), "episodes": int(prog.get("episodes", 0)),
              "data": meta.get("data", [])}
    return ck.Stats.load(init / ck.STATS), record


def _bar(console: Console) -> Progress:
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[status]}"), TimeElapsedColumn(), TextColumn("ETA"),
                    TimeRemainingColumn(), console=console, transient=False)


def train(data: Sequence[str | Path], out: str | Path, policy_cfg: PolicyConfig,
          train_cfg: TrainConfig | None = None, *, console: Console | None = None,
          show_progress: bool = True, until_step: int | None = None,
          init: str | Path | None = None) -> TrainResult:
    """Train (or resume) a policy for ``policy_cfg.task`` into the checkpoint folder ``out``.

    With ``until_step`` the run pauses at that step (checkpointed, resumable, not done): a
    schedule of ``train_cfg.steps`` trained in pieces, e.g. under a fixed compute budget. With
    ``init`` the run starts from that finished checkpoint's weights (see the module docstring);
    ``progress.json`` counts this run's steps and CPU only, ``config.json`` records the init's.
    """
    tcfg = train_cfg or TrainConfig()
    out = Path(out)
    console = console or Console(stderr=True)
    torch.set_num_threads(max(1, tcfg.threads))
    init = None if init is None else Path(init)
    if init is not None and out.resolve() == init.resolve():
        raise LearnError("--init must be another checkpoint folder than --out")
    resume_meta = None
    init_stats, init_record = None, None
    if (out / ck.CONFIG).is_file():
        resume_meta = _check_same_run(out, policy_cfg, tcfg, data, init)
        refs = ck.load_episodes(out)
        fps = int(resume_meta["fps"])
    else:
        if init is not None:
            init_stats, init_record = _load_init(init, policy_cfg)
        if out.exists() and any(out.iterdir()):
            raise LearnError(f"{out} exists, is not empty and holds no checkpoint: choose another --out")
        refs, fps = select_episodes(data, policy_cfg.task, policy_cfg.data)
    torch.manual_seed(tcfg.seed)  # the weights' initialisation is part of the run
    model = DiffusionPolicy(policy_cfg)
    cpu0 = _cpu_with_children()
    with _bar(console) if show_progress else _NullBar() as bar:
        tid = bar.add_task(f"caching {model.encoder.name} inputs", total=len(refs), status="")
        stats = ck.Stats.load(out / ck.STATS) if resume_meta else init_stats
        td = TrainingData(refs, policy_cfg.data, model.encoder, stats,
                          progress=lambda k, n: bar.update(tid, completed=k))
    cache_cpu = _cpu_with_children() - cpu0
    if resume_meta is None:
        extra: dict[str, Any] = {"data": sorted(str(Path(d).resolve()) for d in data),
                                 "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        if policy_cfg.encoder.name == "efficientnet-lite0":
            from tether.learn.efficientnet import weights_sha256

            extra["encoder_weights_sha256"] = weights_sha256()
        if init_record is not None:
            extra["init"] = init_record
        ck.write_meta(out, policy_cfg, tcfg, td.stats, refs, fps, extra)

    device = torch.device(tcfg.device)
    model.to(device)
    params = [p for p in model.parameters() if p.requires_grad]
    optim = torch.optim.AdamW(params, lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(optim, lambda s: lr_factor(s, tcfg))
    if init is not None and resume_meta is None:  # a fresh warm start (a resume loads its state below)
        ck.load_weights_into(model, init / ck.WEIGHTS, f"--init {init}")
    ema = {k: v.detach().clone() for k, v in model.state_dict().items()}
    torch.manual_seed(tcfg.seed)
    rng = np.random.default_rng(tcfg.seed)
    start, cpu_before, wall_before, loss_avg = 0, 0.0, 0.0, float("nan")
    state = ck.load_resume(out) if resume_meta else None
    if state is not None:
        model.load_state_dict(state["model"])
        ema = {k: v.to(device) for k, v in state["ema"].items()}
        optim.load_state_dict(state["optim"])
        start = int(state["step"])
        sched = torch.optim.lr_scheduler.LambdaLR(optim, lambda s: lr_factor(s, tcfg), last_epoch=start - 1)
        torch.set_rng_state(state["torch_rng"])
        rng.bit_generator.state = state["numpy_rng"]
        cpu_before, wall_before = float(state["cpu_s"]), float(state["wall_s"])
        loss_avg = float(state["loss"])
    losses: list[float] = []  # the last 50, for the progress bar
    since_commit: list[float] = []  # mean loss between checkpoints goes into the log
    cpu_mark, wall_mark = time.process_time(), time.perf_counter()

    def spent() -> tuple[float, float]:
        return (cpu_before + time.process_time() - cpu_mark, wall_before + time.perf_counter() - wall_mark)

    def commit(step: int, done: bool) -> None:
        nonlocal loss_avg
        if since_commit:
            loss_avg = float(np.mean(since_commit))
            since_commit.clear()
        cpu_s, wall_s = spent()
        ck.save_weights(out / ck.WEIGHTS, ema)
        ck.save_resume(out, step, model.state_dict(), ema, optim, torch.get_rng_state(),
                       {"numpy_rng": rng.bit_generator.state, "cpu_s": cpu_s, "wall_s": wall_s,
                        "loss": loss_avg})
        ck.write_json(out / ck.PROGRESS, {"step": step, "steps": tcfg.steps, "loss": loss_avg, "cpu_s": cpu_s,
                                          "wall_s": wall_s, "done": done, "episodes": len(refs),
                                          "frames": td.frames})
        with open(out / "train_log.jsonl", "a") as fh:
            fh.write(json.dumps({"step": step, "loss": loss_avg, "lr": sched.get_last_lr()[0],
                                 "cpu_s": round(cpu_s, 2), "wall_s": round(wall_s, 2)}) + "\n")

    stop = tcfg.steps if until_step is None else max(0, min(tcfg.steps, until_step))
    model.train()
    with _bar(console) if show_progress else _NullBar() as bar:
        tid = bar.add_task(f"train {policy_cfg.task}", total=stop, completed=min(start, stop), status="")
        for step in range(start, stop):
            batch = td.sample(tcfg.batch_size, rng)
            loss = model.loss(to_tensor(batch["items"]).to(device),
                              torch.from_numpy(batch["proprio"]).to(device),
                              torch.from_numpy(batch["action"]).to(device))
            optim.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, tcfg.grad_clip)
            optim.step()
            sched.step()
            decay = ema_decay(step, tcfg)
            with torch.no_grad():
                for k, v in model.state_dict().items():
                    if v.dtype.is_floating_point:
                        ema[k].mul_(decay).add_(v.detach(), alpha=1.0 - decay)
                    else:
                        ema[k].copy_(v)
            losses.append(loss.item())
            since_commit.append(losses[-1])
            losses = losses[-50:]
            bar.update(tid, completed=step + 1, status=f"loss {np.mean(losses):.4f}")
            if (step + 1) % tcfg.checkpoint_every == 0 or step + 1 in (tcfg.steps, stop):
                commit(step + 1, step + 1 == tcfg.steps)
    if start >= tcfg.steps and not (out / ck.WEIGHTS).is_file():
        commit(tcfg.steps, True)
    prog = ck.read_json(out / ck.PROGRESS, "training progress")
    return TrainResult(str(out), policy_cfg.task, policy_cfg.encoder.name, int(prog["step"]), len(refs),
                       td.frames,
                       float(prog["loss"]), float(prog["cpu_s"]), float(prog["wall_s"]), cache_cpu, start,
                       sum(p.numel() for p in params))


class _NullBar:
    def __enter__(self) -> _NullBar:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def add_task(self, *args: Any, **kwargs: Any) -> int:
        return 0

    def update(self, *args: Any, **kwargs: Any) -> None:
        return None



