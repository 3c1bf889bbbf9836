"""The conditional 1-D U-Net of Diffusion Policy (Chi et al. 2023): temporal convolutions over an
action chunk, every residual block modulated by FiLM from the diffusion step and the observation.

Input (B, horizon, action_dim) noisy actions, the diffusion timestep (B,) and a global condition
(B, cond_dim); output the predicted noise, same shape as the input. The horizon is halved once per
level below the top, so it must be divisible by ``2 ** (levels - 1)``.
"""

from __future__ import annotations

import math
from itertools import pairwise

import torch
from torch import Tensor, nn

from tether.learn.config import UNetConfig


class StepEmbedding(nn.Module):
    """Sinusoidal embedding of the diffusion step, then a small MLP."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim
        self.mlp = nn.Sequential(nn.Linear(dim, dim * 4), nn.Mish(), nn.Linear(dim * 4, dim))

    def forward(self, t: Tensor) -> Tensor:
        half = self.dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device) / max(half - 1, 1))
        args = t.float()[:, None] * freqs[None]
        return self.mlp(torch.cat([args.sin(), args.cos()], dim=-1))


class ConvNormAct(nn.Sequential):
    def __init__(self, cin: int, cout: int, kernel: int, groups: int) -> None:
        super().__init__(nn.Conv1d(cin, cout, kernel, padding=kernel // 2), nn.GroupNorm(groups, cout),
                         nn.Mish())


class FiLMResidualBlock(nn.Module):
    """Two conv blocks; the condition sets a per-channel scale and shift between them."""

    def __init__(self, cin: int, cout: int, cond_dim: int, kernel: int, groups: int) -> None:
        super().__init__()
        self.first = ConvNormAct(cin, cout, kernel, groups)
        self.second = ConvNormAct(cout, cout, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * cout))
        self.skip = nn.Conv1d(cin, cout, 1) if cin != cout else nn.Identity()

    def forward(self, x: Tensor, film: Tensor) -> Tensor:
        """``film`` (B, 2 * cout): this block's ``self.film`` of the condition, computed by the U-Net."""
        h = self.first(x)
        scale, shift = film.unsqueeze(-1).chunk(2, dim=1)
        h = self.second(h * (1 + scale) + shift)
        return h + self.skip(x)


class ConditionalUnet1D(nn.Module):
    def __init__(self, action_dim: int, cond_dim: int, cfg: UNetConfig) -> None:
        super().__init__()
        k, g = cfg.kernel_size, cfg.groups
        self.step_embedding = StepEmbedding(cfg.step_embed_dim)
        c = cfg.step_embed_dim + cond_dim
        dims = [action_dim, *cfg.down_dims]
        self.down = nn.ModuleList()
        for i, (cin, cout) in enumerate(pairwise(dims)):
            last = i == len(cfg.down_dims) - 1
            self.down.append(nn.ModuleList([
                FiLMResidualBlock(cin, cout, c, k, g), FiLMResidualBlock(cout, cout, c, k, g),
                nn.Conv1d(cout, cout, 3, stride=2, padding=1) if not last else nn.Identity()]))
        top = cfg.down_dims[-1]
        self.mid = nn.ModuleList([FiLMResidualBlock(top, top, c, k, g), FiLMResidualBlock(top, top, c, k, g)])
        self.up = nn.ModuleList()
        rev = list(reversed(cfg.down_dims))
        for cin, cout in pairwise(rev):
            self.up.append(nn.ModuleList([
                FiLMResidualBlock(cin * 2, cout, c, k, g), FiLMResidualBlock(cout, cout, c, k, g),
                nn.ConvTranspose1d(cout, cout, 4, stride=2, padding=1)]))
        self.out = nn.Sequential(ConvNormAct(cfg.down_dims[0], cfg.down_dims[0], k, g),
                                 nn.Conv1d(cfg.down_dims[0], action_dim, 1))

    def blocks(self) -> list[FiLMResidualBlock]:
        """Every FiLM block in the order the forward pass uses them."""
        down = [b for first, second, _ in self.down for b in (first, second)]  # type: ignore[misc]
        up = [b for first, second, _ in self.up for b in (first, second)]  # type: ignore[misc]
        return [*down, *self.mid, *up]  # type: ignore[list-item]

    def film_table(self, timestep: Tensor, cond: Tensor) -> Tensor:
        """Every block's FiLM scale and shift, concatenated: timestep (B,) and cond (B, cond_dim) ->
        (B, F). They depend on the step and the observation only, not on the noisy chunk, so a
        sampler can compute them for all its steps at once (:meth:`denoise` takes them)."""
        c = torch.cat([self.step_embedding(timestep), cond], dim=-1)
        return torch.cat([b.film(c) for b in self.blocks()], dim=-1)

    def denoise(self, x: Tensor, film: Tensor) -> Tensor:
        """x (B, T, A) and :meth:`film_table` rows (B, F) -> the predicted noise (B, T, A)."""
        blocks = iter(self.blocks())
        offset = 0

        def block(h: Tensor) -> Tensor:
            nonlocal offset
            b = next(blocks)
            width = b.film[-1].out_features
            out = b(h, film[:, offset : offset + width])
            offset += width
            return out

        h = x.transpose(1, 2)
        skips = []
        for _, _, downsample in self.down:  # type: ignore[misc]
            h = block(block(h))
            skips.append(h)
            h = downsample(h)
        for _ in self.mid:
            h = block(h)
        for _, _, upsample in self.up:  # type: ignore[misc]
            h = torch.cat([h, skips.pop()], dim=1)
            h = upsample(block(block(h)))
        return self.out(h).transpose(1, 2)

    def forward(self, x: Tensor, timestep: Tensor, cond: Tensor) -> Tensor:
        """x (B, T, A), timestep (B,) or scalar, cond (B, cond_dim) -> (B, T, A)."""
        if timestep.ndim == 0:
            timestep = timestep.expand(x.shape[0])
        return self.denoise(x, self.film_table(timestep, cond))
