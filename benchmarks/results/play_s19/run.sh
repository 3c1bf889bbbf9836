#!/bin/bash
# Nineteenth session: the two spread-drop-off play runs again (issue 11's play data, lost with runs/ at a
# restart), on main at 9cd7b50 frozen in the worktree /work/wt/s19, with today's defaults (vision
# stack, dense matcher, noisy cameras, nothing privileged), 2 Ray workers, 500 attempts per seed.
# Seed 1 records the 10 scripted demos per task (play's own seeds) under its out/demos; seed 2 reuses
# them. Resumable: rerun the same line.
cd /work/wt/s19 && export PYTHONPATH=$PWD/src MUJOCO_GL=egl
R=/work/main/benchmarks/results/play_s19
B=/work/main/runs/bench/s19
/work/main/.venv/bin/python benchmarks/play.py --out $B/play_spread_s1 --attempts 500 --seed 1 \
  --stack vision --workers 2 --spread-dropoffs --results $R/spread_s1 || exit 1
/work/main/.venv/bin/python benchmarks/play.py --out $B/play_spread_s2 --attempts 500 --seed 2 \
  --stack vision --workers 2 --spread-dropoffs --demos $B/play_spread_s1/demos \
  --results $R/spread_s2 || exit 1
echo "play done"
