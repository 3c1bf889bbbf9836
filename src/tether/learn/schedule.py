"""Retraining as play goes on: every N attempts, a Diffusion Policy per task on all successes so far.

Each retraining is a background process chain (``tether learn train`` then ``tether learn eval``)
started without waiting, niced, so play never stalls; its checkpoint, log and result live under
``<run>/learn/<task>/attempt-NNNNNN/``. Training reads only the episodes committed when it starts
(it freezes the list beside the checkpoint) and writes only its own folder and a cache, so play's
appends go on. A killed chain is started again on the next resume and picks up where it was.
The curve of success against play attempts is read back from the result files.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tether.learn.config import TrainConfig

RESULT = "result.json"


@dataclass(frozen=True)
class TrainEvery:
    every: int  # committed attempts between retrainings
    steps: int = TrainConfig.steps  # optimiser steps per retraining (``tether learn train``'s default)
    trials: int = 20  # closed-loop evaluation trials per checkpoint
    seed: int = 0  # evaluation seed (its trial scenes are disjoint from the data's)
    min_successes: int = 5  # a task needs this many successes before its first retraining
    world: str = "sim"

    def __post_init__(self) -> None:
        if self.every < 1 or self.steps < 1 or self.trials < 1:
            raise ValueError(f"train-every settings must be positive: {self}")


class BackgroundTrainer:
    """Starts the retrainings of a play run; ``on_attempt`` is called after each commit."""

    def __init__(self, run: Path, dataset: Path, cfg: TrainEvery, python: str | None = None) -> None:
        self.run = Path(run)
        self.dataset = Path(dataset)
        self.cfg = cfg
        self.python = python or sys.executable
        self.procs: list[subprocess.Popen[bytes]] = []

    def folder(self, task: str, attempts: int) -> Path:
        return self.run / "learn" / task / f"attempt-{attempts:06d}"

    def command(self, task: str, folder: Path) -> str:
        py, c = shlex.quote(self.python), self.cfg
        ckpt = shlex.quote(str(folder / "checkpoint"))
        train = (f"{py} -m tether.cli learn train --data {shlex.quote(str(self.dataset))} "
                 f"--task {shlex.quote(task)} --out {ckpt} --steps {c.steps} --json")
        evaluate = (f"{py} -m tether.cli learn eval --ckpt {ckpt} --task {shlex.quote(task)} "
                    f"--trials {c.trials} --seed {c.seed} --world {c.world} "
                    f"--log {shlex.quote(str(folder / 'trials.json'))} --json")
        result = shlex.quote(str(folder / RESULT))
        return f"{train} && {evaluate} | tail -n 1 > {result}.tmp && mv {result}.tmp {result}"

    def start(self, task: str, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        log = open(folder / "log.txt", "ab")  # noqa: SIM115 - the child keeps it open
        env = {**os.environ, "OMP_WAIT_POLICY": "PASSIVE"}
        self.procs.append(subprocess.Popen(["nice", "-n", "10", "bash", "-c", self.command(task, folder)],
                                           stdout=log, stderr=log, start_new_session=True, env=env))

    def on_attempt(self, attempts: int, successes: Mapping[str, int]) -> None:
        """Every ``every`` attempts, start a retraining per task that has enough successes."""
        if attempts == 0 or attempts % self.cfg.every:
            return
        for task, n in sorted(successes.items()):
            folder = self.folder(task, attempts)
            if n >= self.cfg.min_successes and not folder.exists():
                self.start(task, folder)

    def resume(self) -> list[Path]:
        """Start again every retraining that was cut off (a folder without its result)."""
        restarted = []
        for folder in sorted((self.run / "learn").glob("*/attempt-*")):
            if not (folder / RESULT).exists():
                self.start(folder.parent.name, folder)
                restarted.append(folder)
        return restarted


def curve(run: Path) -> list[dict[str, Any]]:
    """The downstream success of each finished retraining, by task and play attempts."""
    rows = []
    for result in sorted(Path(run).glob(f"learn/*/attempt-*/{RESULT}")):
        try:
            r = json.loads(result.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        rows.append({**r, "task": result.parent.parent.name,
                     "attempts": int(result.parent.name.removeprefix("attempt-"))})
    return sorted(rows, key=lambda r: (r["task"], r["attempts"]))
