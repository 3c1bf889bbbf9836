#!/bin/bash
# Issue 14, eighteenth session: two more passes of the play part on the warm demo cache of s17
# (F: 1 worker first, G: 2 first), 40 attempts per count, steal time recorded by scale.py, the
# machine otherwise idle. ceiling.py then puts them beside the s17 passes.
set -u
cd /work/main
export MUJOCO_GL=egl
O=runs/bench/s17/scale
.venv/bin/python benchmarks/scale.py --out $O --parts play --workers 1,2 --attempts 40 --results benchmarks/results/scale/s18/passF
.venv/bin/python benchmarks/scale.py --out $O --parts play --workers 2,1 --attempts 40 --results benchmarks/results/scale/s18/passG
