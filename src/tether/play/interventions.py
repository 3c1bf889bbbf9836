"""Deciding that the scene needs a person: the intervention detector's interface and its rules.

A detector looks at the scene after an attempt and at the attempts before it, and names a cause
when no task of the library can go on from here (an object fell off the table, the container
tipped, the fruit lies on its side, nothing has changed for a while). The loop then resets the
scene (a person at a real cell; the simulator's reset in sim) and records the cause.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from tether.play.record import AttemptRecord
from tether.world import Observation

NO_PROGRESS_ATTEMPTS = 8  # attempts without success or change that count as an intervention
NO_PROGRESS_MOVE = 0.02  # m: an object that moved less than this has not changed the scene


@runtime_checkable
class InterventionDetector(Protocol):
    name: str
    privileged: bool

    def detect(self, after: Observation, recent: Sequence[AttemptRecord], progress: bool) -> str | None:
        """A cause when the scene needs a person, else None. ``progress``: this attempt succeeded."""
        ...


Resetter = Callable[[np.random.Generator, str], None]  # (rng, cause) -> the scene is ready again


def no_progress(positions: Sequence[Mapping[str, NDArray[np.float64]] | None], progress: Sequence[bool],
                reset: Sequence[bool], window: int = NO_PROGRESS_ATTEMPTS) -> bool:
    """No success and no object moved more than ``NO_PROGRESS_MOVE`` over the last ``window``
    attempts (oldest first; the last is the current one), with no reset in between."""
    if len(positions) < window or any(progress[-window:]) or any(reset[-window:-1]):
        return False
    first, now = positions[-window], positions[-1]
    if not first or not now:
        return False
    moved = [float(np.linalg.norm(np.subtract(now[n], first[n]))) for n in now if n in first]
    return bool(moved) and max(moved) < NO_PROGRESS_MOVE
