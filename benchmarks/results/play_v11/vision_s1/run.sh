#!/bin/bash
# vision stack, seed 1, 2 Ray workers, frozen code at /work/wt/bench-v11; resumable (rerun the same line)
cd /work/wt/bench-v11 && export PYTHONPATH=$PWD/src MUJOCO_GL=egl
exec nice -n 5 /work/main/.venv/bin/python benchmarks/play.py --out /work/main/runs/bench/v11/play_vision_s1 \
  --attempts 500 --seed 1 --stack vision --demos /work/main/runs/bench/v10/demos --workers 2
