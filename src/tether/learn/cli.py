"""``tether learn``: train a Diffusion Policy on tether datasets and evaluate it closed-loop.

Defaults come from the config dataclasses in :mod:`tether.learn.config`. ``eval`` scores in a
world named in :data:`EVALUATORS` ("module:function" strings resolved when the command runs), so
this package imports no world: the simulator's scorer lives in :mod:`tether.sim.learn_eval`.
"""

from __future__ import annotations

import importlib
import json
import os
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

from tether.errors import TetherError
from tether.learn.config import (
    ENCODERS,
    HEADS,
    DataConfig,
    EncoderConfig,
    InferenceConfig,
    PolicyConfig,
    TrainConfig,
)
from tether.learn.errors import LearnError

# torch's OpenMP threads spin while waiting by default; on cores shared with other work that costs
# up to 20x (measured: 6 s instead of 0.2 s per U-Net step with the machine's load at 9)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

app = typer.Typer(no_args_is_help=True,
                  help="Diffusion Policy: train on tether datasets, evaluate in a world.")
console = Console(stderr=True)
_D, _T, _I = DataConfig(), TrainConfig(), InferenceConfig()
# worlds ``tether learn eval`` scores in: name -> "module:function" with evaluate_checkpoint's signature
EVALUATORS: dict[str, str] = {"sim": "tether.sim.learn_eval:evaluate_checkpoint"}


def evaluator(name: str) -> Callable[..., Any]:
    if name not in EVALUATORS:
        raise TetherError(f"unknown world {name!r}; choose one of {', '.join(EVALUATORS)}")
    module, _, fn = EVALUATORS[name].partition(":")
    return getattr(importlib.import_module(module), fn)


def _fail(exc: Exception) -> None:
    console.print("[bold red]error:[/] ", end="")
    console.print(str(exc), markup=False, highlight=False)  # paths and messages as they are
    raise typer.Exit(code=2)


@app.command("train")
def train_cmd(
    data: Annotated[list[Path], typer.Option("--data", help="LeRobot v3 dataset (repeat for several).")],
    task: Annotated[str, typer.Option("--task", help="Train on this task's episodes.")],
    out: Annotated[Path, typer.Option("--out", help="Checkpoint folder (an existing one resumes).")],
    steps: Annotated[int, typer.Option("--steps", help="Optimiser steps.")] = _T.steps,
    encoder: Annotated[str, typer.Option("--encoder",
                                         help=f"One of {', '.join(ENCODERS)}.")] = EncoderConfig().name,
    head: Annotated[str, typer.Option("--head", help=f"What a frozen encoder's maps go through: "
                                      f"{', '.join(HEADS)}.")] = EncoderConfig().head,
    image_size: Annotated[str, typer.Option("--image-size", help="HxW frames are resized to.")]
        = "x".join(map(str, _D.image_size)),
    block: Annotated[int, typer.Option("--block", help="efficientnet-lite0: the last frozen block (2: 24 "
                                       "channels at stride 4; 4: 40 at stride 8).")] = EncoderConfig().block,
    batch_size: Annotated[int, typer.Option("--batch-size")] = _T.batch_size,
    seed: Annotated[int, typer.Option("--seed")] = _T.seed,
    max_episodes: Annotated[int | None, typer.Option("--max-episodes",
                                                     help="Train on the first N selected episodes.")] = None,
    include_failures: Annotated[bool, typer.Option("--include-failures",
                                                   help="Also train on unsuccessful episodes.")] = False,
    cameras: Annotated[str, typer.Option("--cameras",
                                         help="Comma-separated cameras.")] = ",".join(_D.cameras),
    threads: Annotated[int, typer.Option("--threads", help="torch threads.")] = _T.threads,
    checkpoint_every: Annotated[int, typer.Option("--checkpoint-every")] = _T.checkpoint_every,
    device: Annotated[str, typer.Option("--device", help="cpu, or cuda on a GPU machine.")] = _T.device,
    until_step: Annotated[int | None, typer.Option("--until-step", help="Pause at this step "
                                                   "(resumable); the schedule stays --steps long.")] = None,
    init: Annotated[Path | None, typer.Option("--init", help="Start from this finished checkpoint's "
                                              "weights and stats (same policy settings); fresh "
                                              "optimiser and schedule.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON summary last.")] = False,
) -> None:
    """Train (or resume) a Diffusion Policy for TASK on the successful episodes of the datasets."""
    try:
        from tether.learn.train import train

        try:
            h, w = (int(v) for v in image_size.lower().split("x"))
        except ValueError as exc:
            raise LearnError(f"--image-size must be HxW, e.g. 96x128, got {image_size!r}") from exc
        pcfg = PolicyConfig(task, replace(_D, cameras=tuple(c for c in cameras.split(",") if c),
                                          max_episodes=max_episodes, success_only=not include_failures,
                                          image_size=(h, w)),
                            EncoderConfig(name=encoder, head=head, block=block))
        tcfg = replace(_T, steps=steps, batch_size=batch_size, seed=seed, threads=threads,
                       checkpoint_every=checkpoint_every, device=device)
        res = train(data, out, pcfg, tcfg, console=console, until_step=until_step, init=init)
        console.print(f"trained {res.steps} steps on {res.episodes} episodes ({res.frames} frames): "
                      f"loss {res.final_loss:.4f}, {res.cpu_s / 60:.1f} CPU-min; checkpoint {out}")
        if as_json:
            print(json.dumps(res.to_dict()))
    except TetherError as exc:
        _fail(exc)


@app.command("eval")
def eval_cmd(
    ckpt: Annotated[Path, typer.Option("--ckpt", help="Checkpoint folder.")],
    task: Annotated[str, typer.Option("--task")],
    trials: Annotated[int, typer.Option("--trials")] = 20,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    max_steps: Annotated[int | None, typer.Option("--max-steps", help="Step limit per trial "
                                                  "(default 1.5 x the longest training episode).")] = None,
    video: Annotated[Path | None, typer.Option("--video", help="Folder for one MP4 per trial.")] = None,
    log: Annotated[Path | None, typer.Option("--log",
                                             help="Write the per-trial results (JSON) here.")] = None,
    config: Annotated[Path | None, typer.Option("--config", help="Scene config (TOML).")] = None,
    world: Annotated[str, typer.Option("--world", help=f"One of {', '.join(EVALUATORS)}.")] = "sim",
    device: Annotated[str, typer.Option("--device", help="cpu or cuda (the frozen image trunk stays on "
                                        "the CPU).")] = _I.device,
    threads: Annotated[int, typer.Option("--threads", help="torch threads for inference.")] = _I.threads or 1,
    inference_steps: Annotated[int | None, typer.Option("--inference-steps", help="DDIM steps per chunk "
                                                        "(default: the checkpoint's).")] = None,
    action_steps: Annotated[int | None, typer.Option("--action-steps", help="Actions executed per "
                                                     "policy step (default: the checkpoint's).")] = None,
    eager: Annotated[bool, typer.Option("--eager", help="Run the networks eagerly, not as frozen "
                                        "graphs.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON summary last.")] = False,
) -> None:
    """Evaluate a checkpoint closed-loop in the simulated world; success from its predicates."""
    try:
        inference = InferenceConfig(threads=threads, inference_steps=inference_steps, freeze=not eager,
                                    device=device, action_steps=action_steps)
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        evaluate_checkpoint = evaluator(world)
        cols = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                TextColumn("{task.fields[status]}"), TimeElapsedColumn()]
        with Progress(*cols, console=console) as bar:
            tid = bar.add_task(f"diffusion {task}", total=trials, status="")
            wins = [0]

            def on_trial(r) -> None:
                wins[0] += int(r.success)
                bar.update(tid, advance=1, status=f"{wins[0]} successes")

            res = evaluate_checkpoint(ckpt, task, trials=trials, seed=seed, max_steps=max_steps,
                                      config=config, video_dir=video, progress=on_trial, inference=inference)
        if log is not None:
            log.parent.mkdir(parents=True, exist_ok=True)
            log.write_text(json.dumps(res.to_dict(), indent=2) + "\n")
        console.print(f"{res.successes}/{res.trials} successes ({res.success_rate:.2f}); "
                      f"{res.mean_step_ms:.1f} ms per policy step")
        if as_json:
            print(json.dumps(res.summary()))
    except TetherError as exc:
        _fail(exc)
