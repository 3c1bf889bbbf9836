"""Checkpoints: safetensors weights with their config and normalisation stats beside them.

A checkpoint folder holds what acting needs at its top level::

    config.json        policy + training config, the frozen encoder's weights hash, control rate
    stats.json         normalisation of actions and proprioception
    episodes.json      the training episodes (dataset, index, length), fixed at the first start
    model.safetensors  EMA weights of everything trained (the frozen trunk ships in its wheel)
    progress.json      step reached, last loss, CPU and wall seconds so far, whether done

and, while training, ``resume/`` (raw weights, EMA, AdamW moments, random states) for picking
a killed run up where its last checkpoint left it. Every file is written under a temporary name
and moved into place; ``resume/latest`` names the complete step folder and is written last.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from tether.learn.config import PolicyConfig, TrainConfig, from_dict
from tether.learn.errors import LearnError
from tether.learn.normalize import Stats
from tether.learn.windows import EpisodeRef

FORMAT = 1
CONFIG = "config.json"
STATS = "stats.json"
EPISODES = "episodes.json"
WEIGHTS = "model.safetensors"
PROGRESS = "progress.json"
RESUME = "resume"


def _atomic(path: Path, write: Callable[[Path], None]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(path: Path, obj: Any) -> None:
    _atomic(path, lambda p: p.write_text(json.dumps(obj, indent=2) + "\n"))


def read_json(path: Path, what: str) -> Any:
    if not path.is_file():
        raise LearnError(f"{path} is missing ({what})")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise LearnError(f"{path} is corrupt ({what}): {exc}") from exc


def save_weights(path: Path, state: dict[str, torch.Tensor]) -> None:
    tensors = {k: v.detach().to("cpu").contiguous().clone() for k, v in state.items()}
    _atomic(path, lambda p: save_file(tensors, str(p)))


def write_meta(ckpt: Path, policy: PolicyConfig, train: TrainConfig, stats: Stats, refs: list[EpisodeRef],
               fps: int, extra: dict[str, Any]) -> None:
    """The files fixed at a run's first start."""
    stats_tmp = ckpt / STATS
    _atomic(stats_tmp, lambda p: stats.save(p))
    write_json(ckpt / EPISODES, [r.to_dict() for r in refs])
    write_json(ckpt / CONFIG, {"format": FORMAT, "policy": policy.to_dict(), "train": asdict(train),
                               "fps": fps, **extra})


def load_config(ckpt: Path) -> tuple[PolicyConfig, TrainConfig, dict[str, Any]]:
    d = read_json(ckpt / CONFIG, "the checkpoint's config")
    if d.get("format") != FORMAT:
        raise LearnError(f"{ckpt}: checkpoint format {d.get('format')!r}, this tether reads {FORMAT}")
    return PolicyConfig.from_dict(d["policy"]), from_dict(TrainConfig, d["train"]), d


def load_episodes(ckpt: Path) -> list[EpisodeRef]:
    return [EpisodeRef(**r) for r in read_json(ckpt / EPISODES, "the training episodes")]


def load_weights(path: Path) -> dict[str, torch.Tensor]:
    if not path.is_file():
        raise LearnError(f"{path} is missing: the checkpoint has no trained weights yet")
    try:
        return load_file(str(path))
    except Exception as exc:  # safetensors raises its own error types
        raise LearnError(f"{path} is not a readable safetensors file: {exc}") from exc


def load_weights_into(model: torch.nn.Module, path: Path, where: str) -> None:
    """Load ``path``'s trained weights into ``model`` (its frozen trunk comes from its wheel)."""
    missing, unexpected = model.load_state_dict(load_weights(path), strict=False)
    if missing or unexpected:
        raise LearnError(f"{where}: weights do not fit the config (missing {missing[:4]}, "
                         f"unexpected {unexpected[:4]})")


# --- resume state --------------------------------------------------------------------------------


def _optim_tensors(optim: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    sd = optim.state_dict()
    flat = {f"{i}.{k}": (v if torch.is_tensor(v) else torch.tensor(v))
            for i, st in sd["state"].items() for k, v in st.items()}
    return flat, {"param_groups": sd["param_groups"]}


def _optim_state(flat: dict[str, torch.Tensor], meta: dict[str, Any]) -> dict[str, Any]:
    state: dict[int, dict[str, torch.Tensor]] = {}
    for key, v in flat.items():
        i, name = key.split(".", 1)
        state.setdefault(int(i), {})[name] = v
    return {"state": state, "param_groups": meta["param_groups"]}


def save_resume(ckpt: Path, step: int, model: dict[str, torch.Tensor], ema: dict[str, torch.Tensor],
                optim: torch.optim.Optimizer, torch_rng: torch.Tensor, state: dict[str, Any]) -> None:
    """A complete resume point for ``step``; older ones are removed once it is committed."""
    root = ckpt / RESUME
    folder = root / f"step-{step:07d}"
    if folder.exists():
        shutil.rmtree(folder)
    flat, meta = _optim_tensors(optim)
    save_weights(folder / "model.safetensors", model)
    save_weights(folder / "ema.safetensors", ema)
    save_weights(folder / "optim.safetensors", {**flat, "torch_rng": torch_rng})
    write_json(folder / "state.json", {"step": step, "optim": meta, **state})
    _atomic(root / "latest", lambda p: p.write_text(folder.name + "\n"))
    for old in root.glob("step-*"):
        if old.name != folder.name:
            shutil.rmtree(old, ignore_errors=True)


def load_resume(ckpt: Path) -> dict[str, Any] | None:
    """The last committed resume point, or None when there is none."""
    latest = ckpt / RESUME / "latest"
    if not latest.is_file():
        return None
    folder = ckpt / RESUME / latest.read_text().strip()
    state = read_json(folder / "state.json", "the resume state")
    optim = load_weights(folder / "optim.safetensors")
    torch_rng = optim.pop("torch_rng")
    return {"model": load_weights(folder / "model.safetensors"),
            "ema": load_weights(folder / "ema.safetensors"),
            "optim": _optim_state(optim, state.pop("optim")), "torch_rng": torch_rng, **state}


def drop_resume(ckpt: Path) -> None:
    """Remove the resume state (a finished run keeps only what acting needs)."""
    shutil.rmtree(ckpt / RESUME, ignore_errors=True)
