#!/bin/bash
# Issue 14, seventeenth session: the play part of run.sh twice more on the same warm demo folder,
# to see how much one pass varies: pass B with 1 worker first, pass C with 2 workers first.
set -u
cd /work/main
export MUJOCO_GL=egl
O=runs/bench/s17/scale
.venv/bin/python benchmarks/scale.py --out $O --parts play --workers 1,2 --attempts 40 --results benchmarks/results/scale/s17/passB
.venv/bin/python benchmarks/scale.py --out $O --parts play --workers 2,1 --attempts 40 --results benchmarks/results/scale/s17/passC
