#!/bin/bash
# Tenth session: the warm-restart checkpoint with 5 DDIM steps per chunk instead of 10 (eval seeds 0-2),
# for the inference-latency target; run after run_warm.sh TASK has finished.
task=$1
cd /work/main
export MUJOCO_GL=egl
for s in 0 1 2; do
  log=runs/downstream/w60k2/logs/$task-dp-play-warm60k-ddim5-seed$s.json
  [ -f $log ] || .venv/bin/tether learn eval --ckpt runs/downstream/w60k2/$task --task $task --trials 20 --seed $s \
      --inference-steps 5 --log $log --json
done
echo "done $task ddim5"
