#!/bin/bash
# vision stack, seed 2, spread drop-offs, frozen code at /work/wt/s12b (fd45e7c); resumable (rerun the same line).
cd /work/wt/s12b && export PYTHONPATH=$PWD/src MUJOCO_GL=egl
exec /work/main/.venv/bin/python benchmarks/play.py --out /work/main/runs/bench/s12/play_spread_s2 \
  --attempts 500 --seed 2 --stack vision --demos /work/main/runs/bench/v10/demos --workers 2 --spread-dropoffs
