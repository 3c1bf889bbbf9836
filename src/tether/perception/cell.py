"""What a person knows about the cell when setting it up: surfaces, reach, the empty cell.

A real cell gets these from its cell file and one look at the empty table; the simulator from
its scene description (``tether.sim.perception``). Nothing here changes during play.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tether.geometry import CameraCalibration


@dataclass(frozen=True)
class Surface:
    """A horizontal surface things are put on: its top height and its extent (base frame, m)."""

    name: str  # a location of the task library's vocabulary ("table", "shelf")
    z: float
    x: tuple[float, float]
    y: tuple[float, float]

    def contains(self, xy: NDArray[np.float64], margin: float = 0.0) -> bool:
        return bool(self.x[0] - margin <= xy[0] <= self.x[1] + margin
                    and self.y[0] - margin <= xy[1] <= self.y[1] + margin)


@dataclass(frozen=True)
class Zone:
    """Where play may set one role's object down on a surface (its centre; base frame, m)."""

    surface: str
    role: str
    x: tuple[float, float]
    y: tuple[float, float]


@dataclass(frozen=True)
class CellLayout:
    surfaces: tuple[Surface, ...]  # the lowest first; the first is the table
    reach_x: tuple[float, float]  # where tasks still reach on the table
    reach_y: tuple[float, float]
    container_floor: float = 0.01  # m: a fruit in the container rests this far above its base
    zones: tuple[Zone, ...] = ()  # optional play areas per surface and role (spread drop-offs)

    @property
    def table(self) -> Surface:
        return self.surfaces[0]

    def zone(self, surface: str, role: str) -> Zone | None:
        return next((z for z in self.zones if (z.surface, z.role) == (surface, role)), None)

    def in_reach(self, xy: NDArray[np.float64]) -> bool:
        return bool(self.reach_x[0] <= xy[0] <= self.reach_x[1]
                    and self.reach_y[0] <= xy[1] <= self.reach_y[1])

    def volume(self, margin: float = 0.05, top: float = 0.6
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The box where objects can be: over every surface, from just below the table to ``top``."""
        xs = [v for s in self.surfaces for v in s.x]
        ys = [v for s in self.surfaces for v in s.y]
        lo = np.array([min(xs) - margin, min(ys) - margin, self.table.z - 0.02])
        hi = np.array([max(xs) + margin, max(ys) + margin, top])
        return lo, hi


@dataclass(frozen=True)
class CellSetup:
    """The layout plus the empty cell as each static camera saw it (with the arm at home)."""

    layout: CellLayout
    backgrounds: Mapping[str, NDArray[np.uint8]]  # camera -> (H, W, 3)
    calibrations: Mapping[str, CameraCalibration]
    cameras: tuple[str, str] = field(default=("left", "right"))

    def __post_init__(self) -> None:
        for c in self.cameras:
            if c not in self.backgrounds:
                raise ValueError(f"cell setup: no image of the empty cell from camera {c!r}")
            if c not in self.calibrations:
                raise ValueError(f"cell setup: camera {c!r} has no calibration")
