"""The learner's exception: bad data selections, configs or checkpoints, each named."""

from __future__ import annotations

from tether.errors import TetherError


class LearnError(TetherError):
    """Training data, a config or a checkpoint is unusable; the message says why."""
