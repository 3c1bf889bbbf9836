"""Run an action plan in the simulator and record it as an :class:`~tether.episode.Episode`.

This is :meth:`SimWorld.execute`. The episode's metadata carries, besides what the caller gave,
the simulator's own record of the rollout (variant, world fingerprint, object roles, object
poses before and after): privileged facts that only privileged components (the oracle matcher,
the pose-oracle baseline, scorers) read. Success is not decided here: that is the truth
handle's job, once per attempt.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tether.episode import Episode
from tether.world import Outcome, Recording, WorldError, check_actions

if TYPE_CHECKING:
    from tether.sim.world import SimWorld


def run(world: SimWorld, actions: ArrayLike, record: Recording | None = None,
        on_step: Callable[[int], None] | None = None) -> Outcome:
    """Execute ``actions`` open-loop; a plan that leaves the workspace is refused before it moves."""
    try:
        acts = check_actions(actions, world.workspace)
    except WorldError as exc:
        return Outcome(None, 0, 0.0, aborted=True, reason=str(exc))
    initial = world.object_state()
    calib = world.calibrations() if record is not None else {}
    frames: dict[str, NDArray[np.uint8]] = {}  # filled in place: no per-frame copies, no final stack
    if record is not None:
        for c in world.camera_names:
            cc = world.config.cameras[c]
            frames[c] = world.frame_pool.take(len(acts) + 1, cc.height, cc.width)
    states: list[NDArray[np.float64]] = []
    rows: list[NDArray[np.float64]] = []
    t0 = world.data.time

    def observe() -> None:
        if record is not None:
            t = len(states)
            world.render(out={c: f[t] for c, f in frames.items()})
        states.append(world.robot_state())

    for i, a in enumerate(acts):
        observe()
        rows.append(a)
        world.step(a)
        if on_step is not None:
            on_step(i)
    observe()
    rows.append(world.hold_action())
    seconds = float(world.data.time - t0)
    if record is None:
        return Outcome(None, len(acts), seconds)
    meta = {
        "variant": world.variant,
        "scene": world.config.fingerprint(),
        "roles": {"fruit": world.fruit, "container": world.container},
        "initial_objects": initial,
        "final_objects": world.object_state(),
        **dict(record.metadata),
    }
    ep = Episode(
        task=record.task,
        instruction=record.instruction,
        fps=world.config.control_hz,
        frames=frames,
        actions=np.array(rows),
        state=np.array(states),
        calibration=calib,
        success=False,  # set by whoever judges the rollout
        metadata=meta,
    )
    return Outcome(ep, len(acts), seconds)
