"""The Diffusion Policy: observations -> a denoised chunk of ``horizon`` actions.

Training adds DDPM noise to normalised action chunks and regresses it (``diffusers``'
``DDPMScheduler``); acting runs a few DDIM steps (``DDIMScheduler``) from Gaussian noise. The
condition is, for each of the ``obs_steps`` observations, the encoder's features of every camera
and the proprioception, concatenated (global FiLM conditioning).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from diffusers import DDIMScheduler, DDPMScheduler
from torch import Tensor, nn

from tether.learn.config import PolicyConfig
from tether.learn.encoders import Encoder, make_encoder
from tether.learn.representation import MODEL_ACTION_DIM, PROPRIO_DIM
from tether.learn.unet import ConditionalUnet1D

if TYPE_CHECKING:
    from tether.learn.frozen import FrozenGraph


def _schedulers(cfg: PolicyConfig) -> tuple[DDPMScheduler, DDIMScheduler]:
    d = cfg.diffusion
    kw = {"num_train_timesteps": d.train_timesteps, "beta_schedule": d.beta_schedule,
          "prediction_type": d.prediction_type, "clip_sample": True}
    return DDPMScheduler(variance_type="fixed_small", **kw), DDIMScheduler(set_alpha_to_one=True, **kw)


class DiffusionPolicy(nn.Module):
    def __init__(self, cfg: PolicyConfig, encoder: Encoder | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = encoder or make_encoder(cfg.encoder, cfg.data.image_size)
        self.obs_head = self.encoder.head
        n_cam = len(cfg.data.cameras)
        self.cond_dim = cfg.data.obs_steps * (n_cam * cfg.encoder.features + PROPRIO_DIM)
        self.unet = ConditionalUnet1D(MODEL_ACTION_DIM, self.cond_dim, cfg.unet)
        self.noise_scheduler, self.sampler = _schedulers(cfg)
        self._frozen: tuple[FrozenGraph, FrozenGraph] | None = None  # (film table, denoiser)

    def freeze(self) -> None:
        """Sample (and encode frames) through frozen graphs from now on. Inference only: the graphs
        hold a copy of the weights as they are now, so later training or loading does not reach them."""
        from tether.learn.frozen import FrozenGraph

        self.eval()
        self.encoder.freeze()
        if self._frozen is None:
            self._frozen = (FrozenGraph(self.unet, method="film_table"),
                            FrozenGraph(self.unet, method="denoise"))

    def condition(self, items: Tensor, proprio: Tensor) -> Tensor:
        """items (B, obs_steps, cameras, *item), proprio (B, obs_steps, P) -> (B, cond_dim)."""
        b, t, c = items.shape[:3]
        feats = self.obs_head(items.reshape(b * t * c, *items.shape[3:])).reshape(b, t, -1)
        return torch.cat([feats, proprio], dim=-1).reshape(b, -1)

    def loss(self, items: Tensor, proprio: Tensor, action: Tensor, generator: torch.Generator | None = None
             ) -> Tensor:
        cond = self.condition(items, proprio)
        # drawn on the CPU generator (reproducible, resumable) whatever the device
        noise = torch.randn(action.shape, generator=generator).to(action.device)
        steps = torch.randint(0, self.cfg.diffusion.train_timesteps, (action.shape[0],),
                              generator=generator).to(action.device)
        noisy = self.noise_scheduler.add_noise(action, noise, steps)
        pred = self.unet(noisy, steps, cond)
        target = noise if self.cfg.diffusion.prediction_type == "epsilon" else action
        return nn.functional.mse_loss(pred, target)

    @torch.inference_mode()
    def sample(self, cond: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """(B, cond_dim) -> normalised action chunks (B, horizon, action_dim).

        Frozen (:meth:`freeze`), the U-Net's FiLM scales and shifts of all steps are computed in
        one batch before the first step (they do not depend on the noisy chunk) and each step runs
        only the convolutions; eager, each step runs the whole U-Net, as in training."""
        x = torch.randn((cond.shape[0], self.cfg.data.horizon, MODEL_ACTION_DIM),
                        generator=generator).to(cond.device)
        self.sampler.set_timesteps(self.cfg.diffusion.inference_steps)
        steps = self.sampler.timesteps
        if self._frozen is None:
            for t in steps:
                x = self.sampler.step(self.unet(x, t, cond), t, x).prev_sample
            return x
        film_table, denoise = self._frozen
        s, b = len(steps), cond.shape[0]
        films = film_table(steps.to(cond.device).repeat_interleave(b), cond.repeat(s, 1)).reshape(s, b, -1)
        for i, t in enumerate(steps):
            x = self.sampler.step(denoise(x, films[i]), t, x).prev_sample
        return x
