#!/bin/bash
# privileged stack (symbolic planner, sim judge, sim detector), seed 0, 2 Ray workers, frozen code at /work/wt/bench-v11; resumable
cd /work/wt/bench-v11 && export PYTHONPATH=$PWD/src MUJOCO_GL=egl
exec nice -n 5 /work/main/.venv/bin/python benchmarks/play.py --out /work/main/runs/bench/v11/play_priv_s0 \
  --attempts 500 --seed 0 --stack privileged --demos /work/main/runs/bench/v10/demos --workers 2
