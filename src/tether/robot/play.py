"""What play needs from a real cell besides the world: the person's reset and the cell's identity.

``tether play --world franka`` builds ``make_franka_world(cell)`` and hands it to
``tether.play.loop.PlayLoop`` with ``reset=OperatorReset(world)`` and ``truth=None``: a real cell
has no privileged truth, so the planner, judge and detector must be ones that look at
observations (a VLM planner and judge; the ``none`` detector or a VLM one), and a person resets the
scene when the detector asks for one.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from typing import Any

import numpy as np

from tether.robot.config import CellConfig


class OperatorReset:
    """The resetter of a real cell (``tether.play.interventions.Resetter``): the arm goes home,
    then a person is told why the scene needs them and play waits until they press Enter."""

    def __init__(self, world: Any = None, ask: Callable[[str], str] = input) -> None:
        self.world = world
        self.ask = ask
        self.resets = 0

    def __call__(self, rng: np.random.Generator, cause: str) -> None:
        if self.world is not None:
            self.world.go_home()
        self.ask(f"the scene needs a person: {cause}. Put the objects where a task of the library can "
                 "start, step out of the workspace, then press Enter")
        self.resets += 1


def world_info(cell: CellConfig) -> dict[str, str]:
    """What identifies the cell in a play run's saved settings (a resume on another cell, or
    with another calibration, is flagged)."""
    calib = "none"
    if cell.calibration is not None and cell.calibration.is_file():
        calib = hashlib.sha1(cell.calibration.read_bytes()).hexdigest()[:12]
    return {"kind": "franka", "robot": f"{cell.robot.model}@{cell.robot.ip}", "cell": str(cell.source),
            "cameras": ",".join(f"{n}:{c.serial or c.source}" for n, c in cell.cameras.items()),
            "calibration": calib}
