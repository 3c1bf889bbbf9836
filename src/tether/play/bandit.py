"""Which source demos to trust: a UCB bandit whose arms are (task, demo) pairs.

Score = mean reward + c·sqrt(2·ln t / n) over each arm's last ``window`` rewards, where t counts
that task's pulls. Untried arms come first; ties are broken at random. The top k arms become the
policy's candidates, so play keeps exploring demos while favouring those that warp well.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class UCBBandit:
    c: float = 0.5
    window: int = 32
    rewards: dict[str, dict[str, deque[float]]] = field(default_factory=dict)  # task -> arm -> recent
    pulls: dict[str, int] = field(default_factory=dict)  # task -> total pulls

    def scores(self, task: str, arms: Sequence[str]) -> dict[str, float]:
        """UCB score of each arm (inf for untried arms)."""
        hist = self.rewards.get(task, {})
        t = max(self.pulls.get(task, 0), 1)
        out = {}
        for a in arms:
            r = hist.get(a)
            if not r:
                out[a] = math.inf
                continue
            out[a] = float(np.mean(r)) + self.c * math.sqrt(2.0 * math.log(t) / len(r))
        return out

    def select(self, task: str, arms: Sequence[str], k: int, rng: np.random.Generator) -> list[str]:
        """The ``k`` best arms by UCB (untried first, random among ties)."""
        if k <= 0:
            raise ValueError(f"k must be positive, got {k}")
        s = self.scores(task, arms)
        jitter = rng.random(len(arms))
        order = sorted(range(len(arms)), key=lambda i: (-s[arms[i]], jitter[i]))
        return [arms[i] for i in order[:k]]

    def update(self, task: str, arm: str, reward: float) -> None:
        hist = self.rewards.setdefault(task, {})
        hist.setdefault(arm, deque(maxlen=self.window)).append(float(reward))
        self.pulls[task] = self.pulls.get(task, 0) + 1

    def stats(self) -> list[dict[str, Any]]:
        rows = []
        for task, arms in self.rewards.items():
            sc = self.scores(task, list(arms))
            for arm, r in arms.items():
                rows.append({"task": task, "arm": arm, "pulls_in_window": len(r),
                             "mean": float(np.mean(r)) if r else None, "ucb": sc[arm]})
        return rows

    def to_dict(self) -> dict[str, Any]:
        return {"c": self.c, "window": self.window, "pulls": dict(self.pulls),
                "rewards": {t: {a: list(r) for a, r in arms.items()} for t, arms in self.rewards.items()}}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> UCBBandit:
        b = cls(c=float(d["c"]), window=int(d["window"]))
        b.pulls = {k: int(v) for k, v in d.get("pulls", {}).items()}
        b.rewards = {t: {a: deque(r, maxlen=b.window) for a, r in arms.items()}
                     for t, arms in d.get("rewards", {}).items()}
        return b
