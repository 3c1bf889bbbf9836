"""tether.play.stats' intervals: the score equation, and a published worked example."""

from __future__ import annotations

import numpy as np
import pytest

from tether.play.stats import newcombe, wilson


def test_wilson_interval() -> None:
    assert wilson(0, 0) == (0.0, 1.0)
    # the score interval's bounds b solve |k/n - b| = z sqrt(b (1 - b) / n)
    for k, n in ((56, 70), (84, 100), (3, 20)):
        for b in wilson(k, n):
            assert abs(k / n - b) == pytest.approx(1.96 * np.sqrt(b * (1 - b) / n), abs=1e-9)
    assert wilson(20, 20)[1] == 1.0 and wilson(0, 20)[0] == 0.0


def test_newcombe_difference() -> None:
    # Newcombe (1998), "Interval estimation for the difference between independent proportions",
    # example (a): 56/70 - 48/80, method 10 (hybrid score): 0.0524 to 0.3339
    lo, hi = newcombe(56, 70, 48, 80)
    assert lo == pytest.approx(0.0524, abs=5e-4) and hi == pytest.approx(0.3339, abs=5e-4)
    # swapping the rows mirrors the interval; equal rows straddle 0
    assert newcombe(48, 80, 56, 70) == pytest.approx((-hi, -lo))
    lo, hi = newcombe(84, 100, 84, 100)
    assert lo < 0 < hi and lo == pytest.approx(-hi)
