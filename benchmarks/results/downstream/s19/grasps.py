"""Where the pineapple-table-bowl training episodes closed the gripper, relative to the fruit's start:
``python benchmarks/results/downstream/s19/grasps.py [DATASET ...]``.

Always reads play's successes from the committed trajectories of ``../../play_s19/trajectories/``;
each DATASET (a LeRobot v3 folder, e.g. the scripted demos of ``run_scripted.sh`` under
``runs/downstream/s20/demos/``) is measured the same way. Per set: the grasp point (TCP at the first
closing action minus the fruit's start position, mm), the hand's yaw about the fruit's (degrees, modulo
a half turn: the hand is symmetric), the episode length and, for play, which demos were warped.
Writes ``grasps.json`` (the summary and every episode's figures) beside this file when DATASETs are
given, so the comparison stays readable after ``runs/`` is gone."""

import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from tether.data.trajectories import Trajectory, dataset_trajectories, load_trajectories
from tether.episode import ACTION_NAMES, STATE_TCP, STATE_TCP_QUAT
from tether.rotations import yaw_of

HERE = Path(__file__).parent
FILES = HERE.parents[1] / "play_s19" / "trajectories"
TASK = "pineapple-table-bowl"
GRIP = ACTION_NAMES.index("gripper")


def grasp(t: Trajectory) -> dict:
    """One episode's grasp point (mm from the fruit's start), relative yaw (deg) and length (steps)."""
    e = t.episode
    i = int(np.nonzero(e.actions[:, GRIP] > 0.5)[0][0])
    fruit = e.metadata["initial_objects"][e.metadata["roles"]["fruit"]]
    offset = (e.state[i, STATE_TCP] - np.asarray(fruit["position"])) * 1000
    rel = yaw_of(e.state[i, STATE_TCP_QUAT]) - yaw_of(fruit["quat"])
    yaw = float(np.degrees((rel + np.pi / 2) % np.pi - np.pi / 2))
    source = e.metadata.get("play", {}).get("act", {}).get("source")
    return {"offset_mm": offset.round(2).tolist(), "yaw_deg": round(yaw, 2), "steps": len(e.actions),
            "close_step": i, "source": source}


def summary(name: str, rows: list[dict]) -> dict:
    mm = np.array([r["offset_mm"] for r in rows])
    yaws, steps = np.array([r["yaw_deg"] for r in rows]), np.array([r["steps"] for r in rows])
    sources = Counter(r["source"] for r in rows if r["source"] is not None)
    out = {
        "set": name,
        "episodes": len(rows),
        "offset_mean_mm": mm.mean(0).round(1).tolist(),
        "offset_std_mm": mm.std(0).round(1).tolist(),
        "yaw_mean_deg": round(float(yaws.mean()), 1),
        "yaw_std_deg": round(float(yaws.std()), 1),
        "steps_mean": round(float(steps.mean()), 1),
        "steps_std": round(float(steps.std()), 1),
        "warped_demo": dict(sorted(sources.items())),
    }
    print(f"{name}: {len(rows)} {TASK} episodes")
    print(f"  grasp point - fruit start, mm: mean {out['offset_mean_mm']}, std {out['offset_std_mm']}")
    print(f"  hand yaw about the fruit's, deg: mean {out['yaw_mean_deg']}, std {out['yaw_std_deg']}")
    print(f"  episode length, steps: mean {out['steps_mean']}, std {out['steps_std']}")
    if sources:
        print(f"  warped demo: {out['warped_demo']}")
    return out


def main(datasets: list[str]) -> None:
    files = sorted(FILES.glob("*.npz"))
    play = [t for p in files for t in load_trajectories(p) if t.episode.task == TASK]
    sets = {f"play_s19/trajectories ({', '.join(p.name for p in files)})": play}
    for d in datasets:
        sets[d] = dataset_trajectories(d, tasks=[TASK], successes_only=True)
    per = {name: [grasp(t) for t in ts] for name, ts in sets.items()}
    summaries = [summary(name, rows) for name, rows in per.items()]
    if datasets:
        out = {"summary": summaries, "episodes": per}
        (HERE / "grasps.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
