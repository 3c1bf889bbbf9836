"""The simulated cell's set-up for vision: its layout, and the empty cell as the cameras see it.

What a person does once when setting up a real cell — write down the surfaces, clear the table
and take a picture with the arm at home — done here from the scene description and a render of
the scene with its objects taken away. Play's vision components get these, never the truth.
"""

from __future__ import annotations

import numpy as np

from tether.perception.cell import CellLayout, CellSetup, Surface, Zone
from tether.sim.config import SceneConfig
from tether.sim.scene import BOTTOM_THICKNESS
from tether.sim.tasks import REACH_MARGIN
from tether.sim.world import SimWorld


def cell_layout(config: SceneConfig) -> CellLayout:
    t, s = config.table, config.shelf
    table = Surface("table", 0.0, (t.center[0] - t.size[0] / 2, t.center[0] + t.size[0] / 2),
                    (t.center[1] - t.size[1] / 2, t.center[1] + t.size[1] / 2))
    shelf = Surface("shelf", s.middle_z, (s.front_x, s.front_x + s.depth), tuple(s.y_range))  # type: ignore[arg-type]
    r = config.regions["table"]
    # the scene's per-role drop-off regions (table_fruit, table_container) are its play areas
    zones = tuple(Zone("table", role, config.regions[f"table_{role}"].x, config.regions[f"table_{role}"].y)
                  for role in ("fruit", "container") if f"table_{role}" in config.regions)
    return CellLayout((table, shelf), (r.x[0] - REACH_MARGIN, r.x[1] + REACH_MARGIN),
                      (r.y[0] - REACH_MARGIN, r.y[1] + REACH_MARGIN), container_floor=BOTTOM_THICKNESS,
                      zones=zones)


def empty_cell_views(world: SimWorld, cameras: tuple[str, ...] = ("left", "right"), frames: int = 8
                     ) -> dict[str, np.ndarray]:
    """The static cameras' view of the cell with every object taken away and the arm at home
    (the median of a few frames, as a person would average out sensor noise)."""
    saved = world.get_state()
    try:
        world.reset_robot()
        for i, name in enumerate(world.object_names):
            world.set_object_pose(name, np.array([5.0 + i, 5.0, -2.0]))
        import mujoco

        mujoco.mj_forward(world.model, world.data)
        shots = [world.render(list(cameras)) for _ in range(frames)]
    finally:
        world.set_state(saved)
    return {c: np.median(np.stack([s[c] for s in shots]), axis=0).astype(np.uint8) for c in cameras}


def cell_setup(world: SimWorld, cameras: tuple[str, str] = ("left", "right")) -> CellSetup:
    return CellSetup(cell_layout(world.config), empty_cell_views(world, cameras),
                     {c: world.calibration(c) for c in cameras}, cameras)
