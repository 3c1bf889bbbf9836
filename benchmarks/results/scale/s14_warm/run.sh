#!/bin/bash
# Issue 14, sixteenth session: the play part of ../s14 again, 2 workers first and then 1, on the
# same demo folder, whose feature cache the s14 runs had filled: neither count gets a cache the
# other built (in s14 the 2-worker run reused what the 1-worker run before it had cached).
# 'busy' is judged by other sessions' CPU time (tether.cluster.ForeignLoad).
set -u
cd /work/main
export MUJOCO_GL=egl
R=benchmarks/results/scale/s14_warm
.venv/bin/python benchmarks/scale.py --out runs/bench/s14/scale --parts play --workers 2,1 --attempts 40 --results $R
