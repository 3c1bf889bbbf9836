"""The Tether policy's own success on the DP rows' trials (eval seeds 0-4 x 20, the same trial scenes:
``tether.sim.evaluation.trial_rng``), warping play's 10 scripted demos per task with today's default
matcher (dense), as play did. Run on the play rows' code:
``PYTHONPATH=/work/wt/s19/src MUJOCO_GL=egl python benchmarks/results/downstream/s19/run_tether.py``
(resumable: a seed whose log exists is skipped). Logs: ``runs/downstream/s21/logs/TASK-tether-seedS.json``
(the evaluation's full record with each trial, and its CPU seconds)."""

import json
import time
from pathlib import Path

from tether.sim.evaluation import evaluate_policy

DEMOS = Path("runs/bench/s19/play_spread_s1/demos")
LOGS = Path("runs/downstream/s21/logs")


def main() -> None:
    LOGS.mkdir(parents=True, exist_ok=True)
    for task in ("pineapple-table-bowl", "bowl-table-shelf"):
        for seed in range(5):
            log = LOGS / f"{task}-tether-seed{seed}.json"
            if log.is_file():
                continue
            t0 = time.process_time()
            res = evaluate_policy(task, DEMOS, trials=20, seed=seed, num_demos=10)
            out = {**res.to_dict(), "task": task, "seed": seed, "eval_cpu_s": time.process_time() - t0}
            log.write_text(json.dumps(out, indent=1) + "\n")
            print(f"{task} seed {seed}: {res.summary()['successes']}/20", flush=True)


if __name__ == "__main__":
    main()
