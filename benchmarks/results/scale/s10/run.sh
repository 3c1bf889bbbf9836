#!/bin/bash
# issue 14: policy table (tether + sift, 10 demos, 6 tasks x 5 trials) with 1 worker, then 2 Ray workers,
# each from a fresh copy of runs/bench/v10/demos (empty feature cache), on an otherwise idle machine
cd /work/main
export MUJOCO_GL=egl
while kill -0 14952 2>/dev/null; do sleep 5; done
uptime
for w in 1 2; do
  .venv/bin/python benchmarks/scale.py --out /tmp/scale_s10/w$w --parts table --workers $w --trials 5       --results benchmarks/results/scale/s10
  uptime
done
