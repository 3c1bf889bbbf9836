#!/bin/bash
# vision stack, seed 2, frozen code at /work/wt/bench-v11; resumable (rerun the same line).
# Attempts 0-27 ran with --workers 1 (eighth session), 28-499 with --workers 2 (ninth)
cd /work/wt/bench-v11 && export PYTHONPATH=$PWD/src MUJOCO_GL=egl
exec /work/main/.venv/bin/python benchmarks/play.py --out /work/main/runs/bench/v11/play_vision_s2 \
  --attempts 500 --seed 2 --stack vision --demos /work/main/runs/bench/v10/demos --workers 2
