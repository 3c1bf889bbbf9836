#!/bin/bash
# issue 14, second pass: the same table again on the same demo copies, whose caches (summaries and
# features, written by the first pass) are now warm: what the per-task set-up costs
cd /work/main
export MUJOCO_GL=egl
uptime
for w in 1 2; do
  .venv/bin/python benchmarks/scale.py --out /tmp/scale_s10/w$w --parts table --workers $w --trials 5 \
      --results benchmarks/results/scale/s10_warm
  uptime
done
