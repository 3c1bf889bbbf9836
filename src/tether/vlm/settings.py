"""The knobs of a VLM planner or judge, as one frozen dataclass with per-role defaults.

Defaults are chosen as someone paying per request would: JPEG at quality 85 (on the simulator's
frames a sixth of the PNG's bytes at 38 dB PSNR; ``benchmarks/vlm_payload.py``), at most 768 px a
side (Gemini bills an image whose sides are at most 384 px as 258 tokens, a larger one as 258
tokens per 768×768 tile it is cut into, so 768 px is the sharpest image that still costs one
tile: a 1280×720 view costs half), and only the views the paper sends: the two static cameras
for planning, both static cameras and the wrist, before and after, for judging.
Time limits bound what a server that accepts connections and never answers can cost: a plan
gives up after ``budget_s`` = 45 s, a verdict after 120 s, retries included.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, Literal

from tether.vlm.errors import VLMConfigError

ImageFormat = Literal["png", "jpeg"]
IMAGE_FORMATS: tuple[str, ...] = ("png", "jpeg")


@dataclass(frozen=True)
class VLMSettings:
    """How a VLM planner or judge sends its requests; see :data:`PLANNER_SETTINGS` and
    :data:`JUDGE_SETTINGS` for the defaults of each role."""

    timeout_s: float = 20.0
    """Seconds one request may take before it is abandoned (and retried while the budget lasts)."""

    budget_s: float = 45.0
    """Seconds one plan or verdict may take in all, retries and the waits between them included:
    no retry starts once it is spent, and the last request's timeout is cut to what is left."""

    max_attempts: int = 3
    """Requests per call at most (the first one and its retries)."""

    backoff_s: float = 1.0
    """Wait before the first retry; it doubles with each further retry (plus up to 25 % jitter).
    A server's ``Retry-After`` is honoured when it asks for longer."""

    backoff_max_s: float = 8.0
    """The longest wait between two requests."""

    max_side: int | None = 768
    """Images are shrunk (never enlarged) so that their longer side is at most this many pixels;
    ``None`` sends them at full size."""

    image_format: ImageFormat = "jpeg"
    """How images are encoded: "jpeg" (small) or "png" (lossless, about six times larger)."""

    jpeg_quality: int = 85
    """JPEG quality, 1-100."""

    cameras: tuple[str, ...] | None = ("left", "right")
    """The cameras whose images are sent, in this order; ``None`` sends every camera."""

    thinking_budget: int | None = 0
    """Gemini's thinking budget in tokens (0: off, -1: the model decides, ``None``: the model's
    default); OpenAI-compatible servers have no standard field for it and do not get it."""

    def __post_init__(self) -> None:
        if self.cameras is not None and not isinstance(self.cameras, tuple):
            object.__setattr__(self, "cameras", tuple(self.cameras))  # a list from a CLI or TOML
        _positive("timeout_s", self.timeout_s)
        _positive("budget_s", self.budget_s)
        if not isinstance(self.max_attempts, int) or self.max_attempts < 1:
            raise VLMConfigError(f"max_attempts must be an integer >= 1, got {self.max_attempts!r}")
        if self.backoff_s < 0 or self.backoff_max_s < self.backoff_s:
            raise VLMConfigError(f"backoff_s ({self.backoff_s}) must be >= 0 and at most backoff_max_s "
                                 f"({self.backoff_max_s})")
        if self.max_side is not None and (not isinstance(self.max_side, int) or self.max_side < 16):
            raise VLMConfigError(f"max_side must be an integer >= 16 or None, got {self.max_side!r}")
        if self.image_format not in IMAGE_FORMATS:
            raise VLMConfigError(f"image_format must be one of {', '.join(IMAGE_FORMATS)}, "
                                 f"got {self.image_format!r}")
        if not isinstance(self.jpeg_quality, int) or not 1 <= self.jpeg_quality <= 100:
            raise VLMConfigError(f"jpeg_quality must be an integer in 1..100, got {self.jpeg_quality!r}")
        if self.cameras is not None:
            cams = self.cameras
            if not cams or not all(isinstance(c, str) and c for c in cams) or len(set(cams)) != len(cams):
                raise VLMConfigError(f"cameras must be distinct non-empty names (or None for all), "
                                     f"got {cams!r}")
        if self.thinking_budget is not None and (not isinstance(self.thinking_budget, int)
                                                 or self.thinking_budget < -1):
            raise VLMConfigError(f"thinking_budget must be an integer >= -1 or None, "
                                 f"got {self.thinking_budget!r}")

    def with_changes(self, **changes: Any) -> VLMSettings:
        """A copy with some fields changed; an unknown field name is a clear error."""
        unknown = sorted(set(changes) - FIELD_NAMES)
        if unknown:
            raise VLMConfigError(f"unknown VLM setting(s) {', '.join(unknown)}; "
                                 f"the settings are {', '.join(sorted(FIELD_NAMES))}")
        return replace(self, **changes)

    def check_cameras(self, available: Sequence[str]) -> None:
        """Fail at start-up, not mid-play, when a chosen camera is not among ``available``."""
        if self.cameras is None:
            return
        missing = [c for c in self.cameras if c not in available]
        if missing:
            raise VLMConfigError(f"camera(s) {', '.join(missing)} chosen for the VLM are not among the "
                                 f"world's cameras ({', '.join(available)})")


def _positive(name: str, value: float) -> None:
    if not isinstance(value, int | float) or not value > 0:
        raise VLMConfigError(f"{name} must be a positive number of seconds, got {value!r}")


FIELD_NAMES: frozenset[str] = frozenset(f.name for f in fields(VLMSettings))

PLANNER_SETTINGS = VLMSettings()
"""Planning blocks the robot, and with thinking off a plan takes seconds: short limits."""

JUDGE_SETTINGS = VLMSettings(timeout_s=60.0, budget_s=120.0, cameras=("left", "right", "wrist"),
                             thinking_budget=4096)
"""Judging thinks (budget 4096, as in the paper) and runs while the next attempt starts."""
