"""Which task to aim for next: rare successes first, by a softmax over negated success counts."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np


def target_probabilities(successes: Mapping[str, int], tasks: Sequence[str],
                         temperature: float = 10.0) -> np.ndarray:
    """p(task) ∝ exp(−successes / temperature); all tasks equal when none has succeeded."""
    if temperature <= 0:
        raise ValueError(f"temperature must be positive, got {temperature}")
    counts = np.array([float(successes.get(t, 0)) for t in tasks])
    logits = -(counts - counts.min()) / temperature  # shift for numerical safety
    p = np.exp(logits)
    return p / p.sum()


def sample_target(rng: np.random.Generator, successes: Mapping[str, int], tasks: Sequence[str],
                  temperature: float = 10.0) -> str:
    p = target_probabilities(successes, tasks, temperature)
    return str(tasks[int(rng.choice(len(tasks), p=p))])
