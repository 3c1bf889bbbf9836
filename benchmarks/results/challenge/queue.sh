#!/bin/bash
# issue 15's missing numbers, one job at a time (each resumable: re-running this script skips
# finished cells); each step waits while the lead holds the cores (/tmp/lead/HOLD)
cd /work/wt/challenge2
export PYTHONPATH=$PWD/src MUJOCO_GL=egl
PY="nice -n 10 /work/main/.venv/bin/python"
R=runs/challenge2
hold() { while [ -e /tmp/lead/HOLD ]; do sleep 20; done; }
COMMON=(--baselines "" --demos $R/demos --resume)
step() { echo "$(date -u +%T) start $1" >> $R/queue.log; }
step experts_trials; hold; [ -e $R/experts_trials/sim_speed.json ] || $PY benchmarks/sim_speed.py --scenes challenge --seeds 20 --speed-steps 0 --trial-seed 0 --out $R/experts_trials > $R/experts_trials.log 2>&1
step experts_dev; hold; [ -e $R/experts_dev/sim_speed.json ] || $PY benchmarks/sim_speed.py --scenes challenge --seeds 20 --speed-steps 0 --out $R/experts_dev > $R/experts_dev.log 2>&1
step oracle10_tape_pod; hold; $PY benchmarks/policy_table.py --backends oracle --cross-view oracle --num-demos 10 --columns hang-tape,insert-pod "${COMMON[@]}" --out $R/oracle >> $R/oracle.log 2>&1
step sift10; hold; $PY benchmarks/policy_table.py --backends sift --num-demos 10 --columns challenge "${COMMON[@]}" --out $R/sift >> $R/sift.log 2>&1
step oracle10_wipe_cabinet; hold; $PY benchmarks/policy_table.py --backends oracle --cross-view oracle --num-demos 10 --columns wipe-board,open-cabinet "${COMMON[@]}" --out $R/oracle >> $R/oracle.log 2>&1
step speed; hold; [ -e $R/speed/sim_speed.json ] || $PY benchmarks/sim_speed.py --scenes play,challenge --seeds 0 --out $R/speed > $R/speed.log 2>&1
step oracle51; hold; $PY benchmarks/policy_table.py --backends oracle --cross-view oracle --num-demos 5,1 --columns challenge "${COMMON[@]}" --out $R/oracle >> $R/oracle.log 2>&1
step sift51; hold; $PY benchmarks/policy_table.py --backends sift --num-demos 5,1 --columns challenge "${COMMON[@]}" --out $R/sift >> $R/sift.log 2>&1
step done
