"""Dataclass configs of the Diffusion Policy; their defaults are the CLI's defaults.

Defaults follow the published Diffusion Policy where 2 CPU cores allow it (2 observation steps,
horizon 16, 8 executed actions, 100 DDPM training steps, AdamW 1e-4 with cosine decay and EMA),
with a smaller U-Net and frozen, cached image embeddings (see DESIGN.md for the CPU timings that
chose them).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from typing import Any, TypeVar

from tether.learn.errors import LearnError

ENCODERS = ("efficientnet-lite0", "cnn")
HEADS = ("keypoints", "flatten")  # of a frozen encoder's feature maps
DEFAULT_ENCODER = "efficientnet-lite0"  # 5x cheaper per step than the CNN (benchmarks/results/downstream)


@dataclass(frozen=True)
class DataConfig:
    """What one training sample and one policy step see."""

    cameras: tuple[str, ...] = ("left", "right")
    obs_steps: int = 2  # observations the policy conditions on (t-1, t)
    horizon: int = 16  # actions predicted per step, starting at the first observation
    action_steps: int = 8  # of those, executed before the policy looks again
    image_size: tuple[int, int] = (96, 128)  # (height, width) frames are resized to
    success_only: bool = True  # train on successful episodes only
    max_episodes: int | None = None  # per task, the first N selected (None: all)

    def __post_init__(self) -> None:
        if not self.cameras:
            raise LearnError("data.cameras must name at least one camera")
        if self.obs_steps < 1 or self.action_steps < 1:
            raise LearnError("data.obs_steps and data.action_steps must be >= 1")
        if self.obs_steps - 1 + self.action_steps > self.horizon:
            raise LearnError(f"data.horizon {self.horizon} must cover obs_steps - 1 + action_steps "
                             f"= {self.obs_steps - 1 + self.action_steps}")
        if self.horizon % 4:
            raise LearnError(f"data.horizon must be a multiple of 4 (the U-Net halves it twice), "
                             f"got {self.horizon}")
        if len(self.image_size) != 2 or min(self.image_size) < 16:
            raise LearnError(f"data.image_size must be (height, width) >= 16, got {self.image_size}")
        if self.max_episodes is not None and self.max_episodes < 1:
            raise LearnError(f"data.max_episodes must be >= 1, got {self.max_episodes}")


@dataclass(frozen=True)
class EncoderConfig:
    """The image encoder: a small CNN trained from scratch or a frozen pretrained one."""

    name: str = DEFAULT_ENCODER
    features: int = 64  # per camera, after the trainable head
    keypoints: int = 32  # spatial-softmax keypoints per camera
    # cnn
    channels: tuple[int, ...] = (16, 32, 64)
    crop: float = 0.9  # random crop (training) / centre crop (inference), fraction of each side
    # efficientnet-lite0: frozen trunk up to (and including) this block; block 4 ends stage 3
    # (40 channels at stride 8: a 12 x 16 map of a 96 x 128 frame, fine enough for keypoints)
    block: int = 4
    # what the trainable head makes of a frozen map: "keypoints" (spatial-softmax keypoints and the
    # mean feature) or "flatten" (a 1x1 convolution to ``flat_channels``, then a linear layer over
    # every position: where things are stays in the weights, not in a softmax). "flatten" is the
    # default because it is the one that locates a 4-px pineapple (ridge probe 13 mm against 45)
    # and the only one with closed-loop successes (benchmarks/results/downstream/)
    head: str = "flatten"
    flat_channels: int = 8

    def __post_init__(self) -> None:
        if self.name not in ENCODERS:
            raise LearnError(f"unknown encoder {self.name!r}; choose one of {', '.join(ENCODERS)}")
        if not 0.5 <= self.crop <= 1.0:
            raise LearnError(f"encoder.crop must lie in [0.5, 1], got {self.crop}")
        if not 0 <= self.block <= 15:
            raise LearnError(f"encoder.block must lie in 0..15, got {self.block}")
        if self.head not in HEADS:
            raise LearnError(f"unknown encoder.head {self.head!r}; choose one of {', '.join(HEADS)}")
        if self.flat_channels < 1:
            raise LearnError(f"encoder.flat_channels must be >= 1, got {self.flat_channels}")


@dataclass(frozen=True)
class UNetConfig:
    """The conditional 1-D U-Net over action chunks (FiLM conditioning)."""

    down_dims: tuple[int, ...] = (32, 64, 128)
    kernel_size: int = 5
    groups: int = 8
    step_embed_dim: int = 64

    def __post_init__(self) -> None:
        if len(self.down_dims) < 2:
            raise LearnError("unet.down_dims needs at least two levels")
        if any(d % self.groups for d in self.down_dims):
            raise LearnError(f"unet.down_dims {self.down_dims} must be multiples of groups {self.groups}")


@dataclass(frozen=True)
class DiffusionConfig:
    train_timesteps: int = 100  # DDPM steps the noise schedule is defined over
    inference_steps: int = 10  # DDIM steps per policy step
    beta_schedule: str = "squaredcos_cap_v2"
    prediction_type: str = "epsilon"


@dataclass(frozen=True)
class InferenceConfig:
    """How a trained checkpoint is run (not part of what was trained; see benchmarks/dp_latency.py)."""

    threads: int | None = 1  # torch intra-op threads (None: leave torch's); 2 cost ~1/3 more CPU-ms here
    inference_steps: int | None = None  # DDIM steps per chunk (None: the checkpoint's diffusion config)
    # run the frozen encoder trunk and the U-Net as traced, frozen TorchScript graphs (batch norm
    # folded into the convolutions, no Python per layer, FiLM computed for all steps at once):
    # U-Net outputs within ~2e-6 and encoder features within 2e-4 of the eager ones (float16, the
    # training cache's precision, rounds by up to 0.016); executed actions within 0.001 mm
    freeze: bool = True
    device: str = "cpu"
    # normalised proprioception is clipped to +-this before it conditions the model (training's
    # lies in [-1, 1]): a state far outside anything seen (a grasp closed on nothing, a tilt) then
    # reads as the nearest edge instead of driving the network somewhere arbitrary. None: no clip
    proprio_clip: float | None = 1.5
    # actions executed per policy step (None: the checkpoint's data.action_steps). Fewer looks
    # again sooner (more closed-loop, more inference per second); it must stay within the
    # predicted horizon: 1 <= action_steps <= horizon - obs_steps + 1
    action_steps: int | None = None

    def __post_init__(self) -> None:
        if self.action_steps is not None and self.action_steps < 1:
            raise LearnError(f"inference.action_steps must be >= 1 or None, got {self.action_steps}")
        if self.proprio_clip is not None and self.proprio_clip < 1.0:
            raise LearnError(f"inference.proprio_clip must be >= 1 (training lies in [-1, 1]) or None, "
                             f"got {self.proprio_clip}")
        if self.threads is not None and self.threads < 1:
            raise LearnError(f"inference.threads must be >= 1 or None, got {self.threads}")
        if self.inference_steps is not None and self.inference_steps < 1:
            raise LearnError(f"inference.inference_steps must be >= 1, got {self.inference_steps}")


@dataclass(frozen=True)
class TrainConfig:
    # ~75-90 CPU-min on one of these cores; 2500 (the old default) gave 0/20, 12000 0.20 and 30000
    # 0.68 on pineapple-table-bowl (benchmarks/results/downstream/)
    steps: int = 30000
    batch_size: int = 64
    lr: float = 3e-4
    weight_decay: float = 1e-6
    warmup_steps: int = 200
    ema_decay: float = 0.999  # upper bound; warms up as 1 - 1/(1 + step/10)-ish early on
    grad_clip: float = 1.0
    seed: int = 0
    checkpoint_every: int = 250
    threads: int = 2  # torch intra-op threads
    device: str = "cpu"  # "cuda" on a GPU machine (not part of what the run computes: may change on resume)

    def __post_init__(self) -> None:
        if self.steps < 1 or self.batch_size < 1:
            raise LearnError("train.steps and train.batch_size must be >= 1")
        if not 0.0 <= self.ema_decay < 1.0:
            raise LearnError(f"train.ema_decay must lie in [0, 1), got {self.ema_decay}")


@dataclass(frozen=True)
class PolicyConfig:
    """Everything that defines a trained policy; saved as ``config.json`` beside its weights."""

    task: str
    data: DataConfig = field(default_factory=DataConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    unet: UNetConfig = field(default_factory=UNetConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PolicyConfig:
        enc = d.get("encoder")
        if isinstance(enc, dict) and "head" not in enc:
            # saved before the head was a setting: those checkpoints all had the keypoints head
            d = {**d, "encoder": {**enc, "head": "keypoints"}}
        return from_dict(cls, d)


T = TypeVar("T")


def from_dict(cls: type[T], d: dict[str, Any], where: str = "") -> T:
    """Rebuild a (nested) config dataclass from JSON; unknown keys are an error naming them."""
    if not isinstance(d, dict):
        raise LearnError(f"config{where}: expected an object, got {type(d).__name__}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(d) - names)
    if unknown:
        raise LearnError(f"config{where}: unknown field(s) {', '.join(unknown)}")
    kwargs: dict[str, Any] = {}
    for name, value in d.items():
        kwargs[name] = _coerce(hints[name], value, f"{where}.{name}")
    return cls(**kwargs)


def _coerce(tp: Any, value: Any, where: str) -> Any:
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return from_dict(tp, value, where)
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None:
            return None
        inner = [a for a in typing.get_args(tp) if a is not type(None)]
        return _coerce(inner[0], value, where)
    if origin is tuple and isinstance(value, list | tuple):
        return tuple(value)
    return value
