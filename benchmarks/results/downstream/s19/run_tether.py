"""The Tether policy's own success on the DP rows' trials (eval seeds 0-4 x 20, the same trial scenes:
``tether.sim.evaluation.trial_rng``), warping play's 10 scripted demos per task with today's default
matcher (dense), as play did. Run on the play rows' code:
``PYTHONPATH=/work/wt/s19/src MUJOCO_GL=egl python benchmarks/results/downstream/s19/run_tether.py``
(resumable: a seed whose log exists is skipped). Logs: ``runs/downstream/s21/logs/TASK-tether-seedS.json``
(``benchmarks/downstream.py``'s tether row: the evaluation's full record with each trial, its seed and
CPU seconds)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parents[3]))
from downstream import tether_row  # benchmarks/downstream.py

DEMOS = Path("runs/bench/s19/play_spread_s1/demos")
LOGS = Path("runs/downstream/s21/logs")


def main() -> None:
    for task in ("pineapple-table-bowl", "bowl-table-shelf"):
        for seed in range(5):
            d = tether_row(DEMOS, task, 20, seed, LOGS / f"{task}-tether-seed{seed}.json")
            print(f"{task} seed {seed}: {d['successes']}/20", flush=True)


if __name__ == "__main__":
    main()
