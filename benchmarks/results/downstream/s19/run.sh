#!/bin/bash
# Nineteenth session: Diffusion Policy on the spread-drop-off play runs of ../../play_s19/ (seeds 1 and 2,
# 1000 attempts, dense matcher, vision stack, nothing privileged), with the budget and procedure of
# every earlier row (../spread/run.sh, ../longer/run_warm.sh): 30000 steps (seed 0, flatten head, one
# torch thread), eval seeds 0-4 x 20 trials; then 30000 more warm-started (--init, --seed 1), eval
# seeds 0-4. Training and evaluation run on the code that recorded the data (worktree /work/wt/s19).
# Usage: run.sh TASK   (waits for the play runs; resumable: every step skips what is done)
task=$1
B=/work/main/runs/bench/s19
until grep -q "play done" $B/play.log 2>/dev/null; do sleep 60; done
cd /work/main
export MUJOCO_GL=egl PYTHONPATH=/work/wt/s19/src
T=/work/main/.venv/bin/tether
P="--data $B/play_spread_s1/play --data $B/play_spread_s2/play"
W=runs/downstream/s19
mkdir -p $W/logs
first=$W/spread30k/$task
grep -q '"done": true' $first/progress.json 2>/dev/null || $T learn train $P --task $task \
    --out $first --steps 30000 --head flatten --threads 1 --json || exit 1
for s in 0 1 2 3 4; do
  log=$W/logs/$task-dp-spread-30k-seed$s.json
  [ -f $log ] || $T learn eval --ckpt $first --task $task --trials 20 --seed $s --log $log --json || exit 1
done
second=$W/spread60k/$task
grep -q '"done": true' $second/progress.json 2>/dev/null || $T learn train $P --task $task \
    --out $second --steps 30000 --head flatten --threads 1 --seed 1 --init $first --json || exit 1
for s in 0 1 2 3 4; do
  log=$W/logs/$task-dp-spread-warm60k-seed$s.json
  [ -f $log ] || $T learn eval --ckpt $second --task $task --trials 20 --seed $s --log $log --json || exit 1
done
echo "done $task"
