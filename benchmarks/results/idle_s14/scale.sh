#!/bin/bash
# Issue 14 on the idle machine (fourteenth session): play attempts per hour with 1 and 2 workers
# (40 attempts each, the default stack: vision planner/judge/detector, dense matcher, noisy
# cameras), then `make run` (quickstart with 10 demos per task, 30 play attempts) timed with 1 and
# 2 workers. The play part's demos are a copy of runs/bench/v10/demos (the same seeds play's own
# recording uses), so nothing is recorded before it.
set -u
cd /work/main
export MUJOCO_GL=egl
R=benchmarks/results/scale/s14
O=runs/bench/s14/scale
mkdir -p $O $R
[ -d $O/demos ] || cp -r runs/bench/v10/demos $O/demos
{ date -u; uptime; ps -eo pcpu,pid,stat,cmd --sort=-pcpu | head -6; } > $R/machine_before.txt
.venv/bin/python benchmarks/scale.py --out $O --parts play,make-run --workers 1,2 --attempts 40 --results $R
{ date -u; uptime; } > $R/machine_after.txt
