"""The paper's four challenging tasks in the simulated world: contact, articulation, precision.

Each task has its own scene (the play world plus its fixtures, ``configs/challenge.toml``), its
predicate with a reason for every failure, a scene reset, and a scripted expert. The play scene
and its fingerprint are untouched: a world carries challenge fixtures only when its
:class:`~tether.sim.config.SceneConfig` has a ``challenge`` part.

This module stays light (names and instructions only) so that ``tether.sim.tasks`` can dispatch
to it without import cycles.
"""

from __future__ import annotations

CHALLENGE_INSTRUCTIONS: dict[str, str] = {
    "wipe-board": "pick up the sponge and wipe the marks off the whiteboard",
    "open-cabinet": "open the cabinet door by its knob",
    "hang-tape": "hang the roll of tape on the hook",
    "insert-pod": "insert the coffee pod into the machine",
}
CHALLENGE_TASK_NAMES: tuple[str, ...] = tuple(CHALLENGE_INSTRUCTIONS)


def is_challenge(task: str | None) -> bool:
    return task in CHALLENGE_INSTRUCTIONS
