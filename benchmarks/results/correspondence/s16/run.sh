#!/bin/bash
# sift and the shipped dense weights on today's code, for the groups whose 2x target was missed
# (basket, cup) and in distribution: the same demos and 8 scenes per group as ../s13 (sixteenth
# session). Each backend writes its own JSON here; the table combines them.
cd /work/main && export MUJOCO_GL=egl
for b in sift dense; do
  .venv/bin/python benchmarks/correspondence.py --demos runs/bench/v10/demos --backends $b \
    --groups in-distribution,basket,cup --scenes 8 --out benchmarks/results/correspondence/s16
done
