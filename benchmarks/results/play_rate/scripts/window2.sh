#!/bin/bash
# The final quiet window: same-machine rates (before-seam code vs now) and 1 vs 2 Ray workers.
set -x
export MUJOCO_GL=egl
R=/work/main/runs/bench/rate3
mkdir -p $R
uptime
cd /work/wt/bench-before && /usr/bin/time -v env PYTHONPATH=$PWD/src /work/main/.venv/bin/python benchmarks/play.py --out $R/before --attempts 20 --seed 7 --demos /work/main/runs/bench/before20/demos > $R/before.log 2>&1
uptime
cd /work/main && /usr/bin/time -v /work/main/.venv/bin/python benchmarks/results/play_rate/scripts/noiseless_play.py $R/after_noiseless 20 /work/main/runs/bench/rate2/after_noiseless/play/demos > $R/after_noiseless.log 2>&1
uptime
cd /work/main && /usr/bin/time -v /work/main/.venv/bin/python benchmarks/play.py --out $R/after_vision --attempts 20 --seed 7 --stack vision --demos /work/main/runs/bench/v10/demos > $R/after_vision.log 2>&1
uptime
cd /work/main && /work/main/.venv/bin/python benchmarks/scale.py --out /work/main/runs/bench/scale3 --parts play --workers 1,2 --attempts 10 --results /work/main/runs/bench/scale3/results > /work/main/runs/bench/scale3.log 2>&1
uptime
