"""Where play's pineapple-table-bowl successes closed the gripper, relative to the fruit's start:
``python benchmarks/results/downstream/s19/grasps.py`` (reads the committed trajectories of
``../../play_s19/trajectories/``). Prints the mean and spread of the grasp point (TCP at the first
closing action minus the fruit's start position, mm), of the hand's yaw about the fruit's
(degrees, modulo a half turn: the hand is symmetric) and of the episode length, and which demos
were warped."""

from collections import Counter
from pathlib import Path

import numpy as np

from tether.data.trajectories import load_trajectories
from tether.episode import ACTION_NAMES, STATE_TCP, STATE_TCP_QUAT
from tether.rotations import yaw_of

FILES = Path(__file__).parents[2] / "play_s19" / "trajectories"
TASK = "pineapple-table-bowl"
GRIP = ACTION_NAMES.index("gripper")


def main() -> None:
    offsets, yaws, lengths, sources = [], [], [], Counter()
    for path in sorted(FILES.glob("*.npz")):
        for t in load_trajectories(path):
            e = t.episode
            if e.task != TASK:
                continue
            i = int(np.nonzero(e.actions[:, GRIP] > 0.5)[0][0])
            fruit = e.metadata["initial_objects"][e.metadata["roles"]["fruit"]]
            offsets.append(e.state[i, STATE_TCP] - np.asarray(fruit["position"]))
            rel = yaw_of(e.state[i, STATE_TCP_QUAT]) - yaw_of(fruit["quat"])
            yaws.append(np.degrees((rel + np.pi / 2) % np.pi - np.pi / 2))
            lengths.append(len(e.actions))
            sources[e.metadata["play"]["act"]["source"]] += 1
    mm = np.array(offsets) * 1000
    print(f"{len(mm)} {TASK} successes in {FILES.name}/")
    print(f"grasp point - fruit start, mm: mean {mm.mean(0).round(1)}, std {mm.std(0).round(1)}")
    print(f"hand yaw about the fruit's, deg: mean {np.mean(yaws):.1f}, std {np.std(yaws):.1f}")
    print(f"episode length, steps: mean {np.mean(lengths):.1f}, std {np.std(lengths):.1f}")
    print(f"warped demo: {dict(sorted(sources.items()))}")


if __name__ == "__main__":
    main()
