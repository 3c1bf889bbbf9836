#!/bin/bash
# DP on both vision play runs (seed 1 + seed 2), 30000 steps, one task per call; then eval seeds 1, 2
task=$1
cd /work/main
export MUJOCO_GL=egl
P="--play runs/bench/v11/play_vision_s1/play --play runs/bench/v11/play_vision_s2/play"
.venv/bin/python benchmarks/downstream.py --demos-root runs/downstream/demos $P --work runs/downstream/w30k2 \
    --out runs/downstream/out_2runs_$task --steps 30000 --threads 1 --head flatten --tasks $task --rows dp-play
for s in 1 2; do
  log=runs/downstream/w30k2/logs/$task-dp-play-flatten-seed$s.json
  [ -f $log ] || .venv/bin/tether learn eval --ckpt runs/downstream/w30k2/$task/dp-play-efficientnet-lite0-flatten \
      --task $task --trials 20 --seed $s --log $log --json
done
echo "done $task"
