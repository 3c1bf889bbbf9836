#!/bin/bash
# Issue 14, seventeenth session: two more passes of the play part (D: 1 worker first, E: 2 first),
# with scale.py now recording the virtual machine's steal time per part (passes A-C predate it;
# their steal is read off procstat.log, /proc/stat every 30 s).
set -u
cd /work/main
export MUJOCO_GL=egl
O=runs/bench/s17/scale
.venv/bin/python benchmarks/scale.py --out $O --parts play --workers 1,2 --attempts 40 --results benchmarks/results/scale/s17/passD
.venv/bin/python benchmarks/scale.py --out $O --parts play --workers 2,1 --attempts 40 --results benchmarks/results/scale/s17/passE
