"""A trained checkpoint as something that acts: observations in, the next chunk of world actions out.

:class:`ChunkPolicy` loads ``config.json``, ``stats.json`` and the EMA weights, rebuilds the frozen
encoder trunk from its wheel (checking the weights are the ones it was trained with), and turns
the last ``obs_steps`` :class:`~tether.world.Observation` s into ``action_steps`` actions
(x, y, z, qw, qx, qy, qz, gripper). Images are resized exactly as the training cache resized them.

A chunk's cost on the CPU is the frozen encoder on every new frame (in the rollout both
observations of a chunk are new: it looks after all but the last action and after the last, so
nothing carries over from the previous chunk, except in the first chunk, whose one frame is used
twice) and ``inference_steps`` U-Net evaluations. :class:`~tether.learn.config.InferenceConfig`
runs both as frozen graphs by default (:mod:`tether.learn.frozen`) on one thread; numbers in
``benchmarks/results/downstream/first_pass/README.md``.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray

from tether.learn import checkpoint as ck
from tether.learn.config import InferenceConfig
from tether.learn.encoders import to_tensor
from tether.learn.errors import LearnError
from tether.learn.normalize import Stats
from tether.learn.policy import DiffusionPolicy
from tether.learn.representation import model_to_actions, state_to_proprio
from tether.world import Observation


class ChunkPolicy:
    def __init__(self, checkpoint: str | Path, inference: InferenceConfig | None = None, *,
                 seed: int = 0) -> None:
        """``inference`` says how to run it (threads, DDIM steps, frozen graphs, device)."""
        self.checkpoint = Path(checkpoint)
        self.inference = inference or InferenceConfig()
        self.config, self.train_config, meta = ck.load_config(self.checkpoint)
        steps = self.inference.inference_steps
        if steps is not None:
            if not 1 <= steps <= self.config.diffusion.train_timesteps:
                raise LearnError(f"inference_steps must lie in 1..{self.config.diffusion.train_timesteps}")
            diffusion = replace(self.config.diffusion, inference_steps=steps)
            self.config = replace(self.config, diffusion=diffusion)
        k = self.inference.action_steps
        if k is not None:
            most = self.config.data.horizon - self.config.data.obs_steps + 1
            if k > most:
                raise LearnError(f"inference.action_steps {k} exceeds what a chunk predicts after its "
                                 f"observations ({most} = horizon {self.config.data.horizon} - obs_steps "
                                 f"{self.config.data.obs_steps} + 1)")
            self.config = replace(self.config, data=replace(self.config.data, action_steps=k))
        self.stats = Stats.load(self.checkpoint / ck.STATS)
        if self.inference.threads is not None:
            torch.set_num_threads(self.inference.threads)
        self.model = DiffusionPolicy(self.config)
        want = meta.get("encoder_weights_sha256")
        if want is not None:
            from tether.learn.efficientnet import weights_sha256

            if weights_sha256() != want:
                raise LearnError(f"{self.checkpoint} was trained on other EfficientNet-Lite0 weights "
                                 f"(sha256 {want[:12]}…, installed {weights_sha256()[:12]}…)")
        ck.load_weights_into(self.model, self.checkpoint / ck.WEIGHTS, str(self.checkpoint))
        self.model.eval()
        self.device = torch.device(self.inference.device)
        self.model.to(self.device)
        if self.inference.freeze:
            self.model.freeze()
            self._warm_up()
        self.fps = int(meta.get("fps", 15))
        self.generator = torch.Generator().manual_seed(seed)
        self._items: OrderedDict[tuple[str, str], NDArray] = OrderedDict()
        self.last_ms = 0.0
        self.last_cpu_ms = 0.0

    def _warm_up(self) -> None:
        """Trace the graphs now, not in the first chunk of a rollout (TorchScript optimises a graph on
        its first calls, so each runs a few times)."""
        h, w = self.config.data.image_size
        for _ in range(3):
            self.model.encoder.precompute(np.zeros((len(self.cameras), h, w, 3), np.uint8))
        self.model.sample(torch.zeros((1, self.model.cond_dim), device=self.device), torch.Generator())

    @property
    def task(self) -> str:
        return self.config.task

    @property
    def cameras(self) -> tuple[str, ...]:
        return self.config.data.cameras

    @property
    def obs_steps(self) -> int:
        return self.config.data.obs_steps

    @property
    def action_steps(self) -> int:
        return self.config.data.action_steps

    def reset(self, seed: int | None = None) -> None:
        """Forget cached per-frame items (a new episode); reseed the sampling noise."""
        self._items.clear()
        if seed is not None:
            self.generator.manual_seed(seed)

    def _encode(self, obs: Observation) -> None:
        """Compute the items of ``obs``'s cameras not cached yet, all cameras in one encoder call."""
        missing = [c for c in self.cameras if (obs.frame_id, c) not in self._items]
        if not missing:
            return
        images = [obs.images[c] for c in missing]
        if len({im.shape for im in images}) == 1:
            items = list(self.model.encoder.precompute(np.stack(images)))
        else:  # cameras of different sizes: one call each
            items = [self.model.encoder.precompute(im[None])[0] for im in images]
        for c, item in zip(missing, items, strict=True):
            self._items[(obs.frame_id, c)] = item
        while len(self._items) > 4 * len(self.cameras) * self.obs_steps:
            self._items.popitem(last=False)

    def act(self, history: Sequence[Observation]) -> NDArray[np.float64]:
        """The next ``action_steps`` world actions from the most recent observations (oldest first)."""
        if not history:
            raise LearnError("act() needs at least one observation")
        t0, c0 = time.perf_counter(), time.process_time()
        recent = list(history)[-self.obs_steps :]
        recent = [recent[0]] * (self.obs_steps - len(recent)) + recent
        for obs in recent:
            obs.require(self.cameras)
        for obs in recent:
            self._encode(obs)
        items = np.stack([[self._items[(o.frame_id, c)] for c in self.cameras] for o in recent])[None]
        proprio = self.stats.proprio.normalize(state_to_proprio(np.stack([o.robot.vector() for o in recent])))
        if self.inference.proprio_clip is not None:
            proprio = np.clip(proprio, -self.inference.proprio_clip, self.inference.proprio_clip)
        with torch.inference_mode():
            cond = self.model.condition(to_tensor(items).to(self.device),
                                        torch.from_numpy(proprio[None]).float().to(self.device))
            chunk = self.model.sample(cond, self.generator)[0].cpu().numpy()
        actions = model_to_actions(self.stats.action.unnormalize(chunk))
        first = self.obs_steps - 1
        self.last_ms = (time.perf_counter() - t0) * 1000
        self.last_cpu_ms = (time.process_time() - c0) * 1000
        return actions[first : first + self.action_steps]
