"""Image encoders, by name: a small CNN trained from scratch, or a frozen pretrained trunk whose
per-frame feature maps are computed once and cached beside the dataset.

Both end in spatial-softmax keypoints (the expected image position of each learned feature
channel, Levine et al. 2016), which keep *where* things are, what a reaching policy needs.

An :class:`Encoder` says what the dataset must store per frame (:meth:`Encoder.precompute`: the
resized frames for ``cnn``, the frozen trunk's feature maps for ``efficientnet-lite0``) and owns
the trainable ``head`` that turns a stored item into a feature vector. The frozen trunk is not part
of the head, so checkpoints hold only what was trained.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from tether.learn.config import EncoderConfig
from tether.learn.errors import LearnError


def resize_frames(frames: NDArray[np.uint8], size: tuple[int, int]) -> NDArray[np.uint8]:
    """(N, H, W, 3) -> (N, h, w, 3) with area averaging, the one resize training and inference share."""
    h, w = size
    if frames.shape[1:3] == (h, w):
        return np.ascontiguousarray(frames)
    return np.stack([cv2.resize(f, (w, h), interpolation=cv2.INTER_AREA) for f in frames])


class SpatialSoftmax(nn.Module):
    """(B, C, H, W) -> (B, 2K): the softmax-weighted mean (x, y) in [-1, 1] of K learned maps."""

    def __init__(self, channels: int, keypoints: int) -> None:
        super().__init__()
        self.project = nn.Conv2d(channels, keypoints, 1)
        self.log_temperature = nn.Parameter(torch.zeros(()))

    def forward(self, x: Tensor) -> Tensor:
        b, _, h, w = x.shape
        logits = self.project(x).flatten(2) / self.log_temperature.exp()
        attn = logits.softmax(dim=-1)  # (B, K, H*W)
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, h, device=x.device),
                                torch.linspace(-1, 1, w, device=x.device), indexing="ij")
        grid = torch.stack([xs.flatten(), ys.flatten()], dim=-1)  # (H*W, 2)
        return (attn @ grid).reshape(b, -1)


class CNNHead(nn.Module):
    """uint8 (B, H, W, 3) frames -> (B, features): crop, GroupNorm conv stack, keypoints, linear."""

    def __init__(self, cfg: EncoderConfig, image_size: tuple[int, int]) -> None:
        super().__init__()
        h, w = image_size
        self.crop = (max(8, round(h * cfg.crop)), max(8, round(w * cfg.crop)))
        layers: list[nn.Module] = []
        cin = 3
        for i, cout in enumerate(cfg.channels):
            layers += [nn.Conv2d(cin, cout, 5 if i == 0 else 3, stride=2, padding=2 if i == 0 else 1),
                       nn.GroupNorm(min(8, cout), cout), nn.ReLU(inplace=True),
                       nn.Conv2d(cout, cout, 3, padding=1), nn.GroupNorm(min(8, cout), cout),
                       nn.ReLU(inplace=True)]
            cin = cout
        self.trunk = nn.Sequential(*layers)
        self.keypoints = SpatialSoftmax(cin, cfg.keypoints)
        self.out = nn.Sequential(nn.Linear(2 * cfg.keypoints, cfg.features), nn.ReLU())

    def _crop(self, x: Tensor) -> Tensor:
        ch, cw = self.crop
        h, w = x.shape[-2:]
        if self.training:  # one random crop per image
            b = x.shape[0]
            top = torch.randint(0, h - ch + 1, (b,)).to(x.device)  # drawn on the CPU generator
            left = torch.randint(0, w - cw + 1, (b,)).to(x.device)
            rows = top[:, None] + torch.arange(ch, device=x.device)[None]  # (B, ch)
            cols = left[:, None] + torch.arange(cw, device=x.device)[None]
            idx_b = torch.arange(b, device=x.device)[:, None, None]
            return x[idx_b, :, rows[:, :, None], cols[:, None, :]].permute(0, 3, 1, 2)
        top, left = (h - ch) // 2, (w - cw) // 2
        return x[:, :, top : top + ch, left : left + cw]

    def forward(self, frames: Tensor) -> Tensor:
        x = frames.permute(0, 3, 1, 2).float() / 127.5 - 1.0
        return self.out(self.keypoints(self.trunk(self._crop(x))))


class EmbeddingHead(nn.Module):
    """Frozen feature maps (B, C, h, w) -> (B, features): keypoints plus the mean feature, linear."""

    def __init__(self, cfg: EncoderConfig, channels: int) -> None:
        super().__init__()
        self.norm = nn.GroupNorm(1, channels)
        self.keypoints = SpatialSoftmax(channels, cfg.keypoints)
        self.out = nn.Sequential(nn.Linear(2 * cfg.keypoints + channels, cfg.features), nn.ReLU())

    def forward(self, maps: Tensor) -> Tensor:
        x = self.norm(maps.float())
        return self.out(torch.cat([self.keypoints(x), x.mean(dim=(2, 3))], dim=-1))


class FlatHead(nn.Module):
    """Frozen feature maps (B, C, h, w) -> (B, features): a 1x1 convolution to a few channels, then
    one linear layer over all positions. Trained in a policy, it locates the pineapple's start to
    13 mm against the keypoints head's 45 mm (a leave-one-out probe; the policy's success was the
    same, 0/20: benchmarks/results/downstream/README.md)."""

    def __init__(self, cfg: EncoderConfig, channels: int, size: tuple[int, int]) -> None:
        super().__init__()
        self.norm = nn.GroupNorm(1, channels)
        self.reduce = nn.Conv2d(channels, cfg.flat_channels, 1)
        self.out = nn.Sequential(nn.Flatten(), nn.Linear(cfg.flat_channels * size[0] * size[1], cfg.features),
                                 nn.ReLU())

    def forward(self, maps: Tensor) -> Tensor:
        return self.out(self.reduce(self.norm(maps.float())))


class Encoder:
    """What one encoder needs stored per frame, its cache key, and its trainable head."""

    def __init__(self, name: str, head: nn.Module, cache_key: str, item_shape: tuple[int, ...],
                 item_dtype: np.dtype, precompute: Callable[[NDArray[np.uint8]], NDArray], ) -> None:
        self.name = name
        self.head = head
        self.cache_key = cache_key  # names the per-frame items on disk
        self.item_shape = item_shape  # of one stored item
        self.item_dtype = item_dtype
        self._precompute = precompute

    def precompute(self, frames: NDArray[np.uint8]) -> NDArray:
        """Native-size frames (N, H, W, 3) -> the stored items (N, *item_shape)."""
        return self._precompute(frames)

    def freeze(self) -> None:
        """Compute items through a frozen graph from now on (inference; a no-op where nothing is run)."""
        freeze = getattr(self._precompute, "freeze", None)
        if freeze is not None:
            freeze()


def _make_cnn(cfg: EncoderConfig, image_size: tuple[int, int]) -> Encoder:
    h, w = image_size
    return Encoder("cnn", CNNHead(cfg, image_size), f"frames-{h}x{w}", (h, w, 3), np.dtype(np.uint8),
                   lambda frames: resize_frames(frames, image_size))


class _TrunkUpTo(nn.Module):
    """uint8 (B, 3, H, W) -> the pretrained network's features after one block."""

    def __init__(self, net: nn.Module, block: int) -> None:
        super().__init__()
        self.net = net
        self.block = block

    def forward(self, x: Tensor) -> Tensor:
        return self.net.trunk(self.net.preprocess(x), self.block)


class FrozenTrunk:
    """The pretrained network, never trained and never saved in a checkpoint (it ships in a wheel).

    Training caches are computed eagerly; :meth:`freeze` (inference) runs it as a frozen graph
    with batch norm folded into the convolutions, which moves features by < 2e-4 (float16, the
    stored precision, rounds them by up to 0.016).
    """

    def __init__(self, block: int, image_size: tuple[int, int], batch: int = 32) -> None:
        from tether.learn.efficientnet import load_pretrained

        self.net = load_pretrained()
        self.block = block
        self.image_size = image_size
        self.batch = batch
        self.run: Callable[[Tensor], Tensor] = _TrunkUpTo(self.net, block)

    def freeze(self) -> None:
        from tether.learn.frozen import FrozenGraph

        if not isinstance(self.run, FrozenGraph):
            self.run = FrozenGraph(_TrunkUpTo(self.net, self.block))

    @torch.inference_mode()
    def __call__(self, frames: NDArray[np.uint8]) -> NDArray[np.float16]:
        small = resize_frames(frames, self.image_size)
        out = []
        for i in range(0, len(small), self.batch):
            x = torch.from_numpy(small[i : i + self.batch]).permute(0, 3, 1, 2)
            out.append(self.run(x).to(torch.float16).numpy())
        return np.concatenate(out)


def _make_efficientnet(cfg: EncoderConfig, image_size: tuple[int, int]) -> Encoder:
    from tether.learn.efficientnet import weights_sha256

    trunk = FrozenTrunk(cfg.block, image_size)
    probe = trunk(np.zeros((1, *image_size, 3), np.uint8))
    c, fh, fw = probe.shape[1:]
    h, w = image_size
    key = f"efficientnet-lite0-b{cfg.block}-{h}x{w}-{weights_sha256()[:10]}"
    head = EmbeddingHead(cfg, c) if cfg.head == "keypoints" else FlatHead(cfg, c, (fh, fw))
    return Encoder("efficientnet-lite0", head, key, (c, fh, fw), np.dtype(np.float16), trunk)


ENCODER_FACTORIES: dict[str, Callable[[EncoderConfig, tuple[int, int]], Encoder]] = {
    "cnn": _make_cnn,
    "efficientnet-lite0": _make_efficientnet,
}


def make_encoder(cfg: EncoderConfig, image_size: tuple[int, int]) -> Encoder:
    if cfg.name not in ENCODER_FACTORIES:
        raise LearnError(f"unknown encoder {cfg.name!r}; choose one of {', '.join(ENCODER_FACTORIES)}")
    return ENCODER_FACTORIES[cfg.name](cfg, tuple(image_size))  # type: ignore[arg-type]


def to_tensor(items: NDArray) -> Tensor:
    """Stored items as a tensor the head takes (uint8 frames stay uint8; maps become float)."""
    t = torch.from_numpy(np.ascontiguousarray(items))
    return t if t.dtype == torch.uint8 else t.float()



