#!/bin/bash
# vision stack with the dense matcher (the new default), seed 1, 2 Ray workers, the demos of
# runs/bench/v10/demos; resumable (rerun the same line). Compare: ../../play_v11/vision_s1 (sift).
cd /work/main && export MUJOCO_GL=egl
exec .venv/bin/python benchmarks/play.py --out runs/bench/s14/play_dense_s1 \
  --attempts 500 --seed 1 --stack vision --correspondence dense --demos runs/bench/v10/demos --workers 2 \
  --results benchmarks/results/play_s14/dense_s1
