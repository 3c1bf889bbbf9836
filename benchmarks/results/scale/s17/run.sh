#!/bin/bash
# Issue 14, seventeenth session: play and make run on 1 vs 2 workers after f48ccac, where the
# workers return episodes with their videos encoded (tether.data.encoded) and the driver only
# writes files. Same settings as ../s14_warm (default stack, 10 demos per task, 40 attempts).
# 1. a 2-worker warm-up on the same demo folder fills its summary and matcher-feature cache
#    (not reported; results in runs/), so neither measured count builds what the other reuses;
# 2. play, 2 workers first, then 1; 3. make run (quickstart + 30 attempts), 1 then 2 workers.
set -u
cd /work/main
export MUJOCO_GL=egl
R=benchmarks/results/scale/s17
O=runs/bench/s17/scale
.venv/bin/python benchmarks/scale.py --out $O --parts play --workers 2 --attempts 10 --results runs/bench/s17/warmup
.venv/bin/python benchmarks/scale.py --out $O --parts play --workers 2,1 --attempts 40 --results $R
.venv/bin/python benchmarks/scale.py --out $O --parts make-run --workers 1,2 --results $R
