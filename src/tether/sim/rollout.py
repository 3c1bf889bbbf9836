"""Execute an action plan in the simulator and record it as an :class:`~tether.episode.Episode`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tether.episode import Episode
from tether.sim import tasks
from tether.sim.world import SimWorld


def execute(
    world: SimWorld,
    actions: NDArray[np.float64],
    task: str,
    *,
    record: bool = True,
    metadata: dict[str, Any] | None = None,
    on_step: Callable[[int], None] | None = None,
) -> tuple[Episode | None, bool]:
    """Run ``actions`` open-loop; returns (episode or None, success from the predicates)."""
    start = world.object_poses()
    initial = world.object_state()
    calib = world.calibrations() if record else {}
    frames: dict[str, list[NDArray[np.uint8]]] = {c: [] for c in world.camera_names}
    states: list[NDArray[np.float64]] = []
    rows: list[NDArray[np.float64]] = []

    def observe() -> None:
        if record:
            for cam, img in world.render().items():
                frames[cam].append(img)
        states.append(world.robot_state())

    for i, a in enumerate(actions):
        observe()
        rows.append(np.asarray(a, float))
        world.step(a)
        if on_step is not None:
            on_step(i)
    observe()
    rows.append(world.hold_action())
    ok = tasks.success(world, task, start)
    if not record:
        return None, ok
    meta = {
        "variant": world.variant,
        "scene": world.config.fingerprint(),
        "roles": {"fruit": world.fruit, "container": world.container},
        "initial_objects": initial,
        "final_objects": world.object_state(),
        **(metadata or {}),
    }
    ep = Episode(
        task=task,
        instruction=tasks.instruction(task, world),
        fps=world.config.control_hz,
        frames={c: np.stack(v) for c, v in frames.items()},
        actions=np.array(rows),
        state=np.array(states),
        calibration=calib,
        success=ok,
        metadata=meta,
    )
    return ep, ok
