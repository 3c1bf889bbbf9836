#!/bin/bash
# Tenth session: 30000 more steps on both play runs, warm-started from the 30000-step checkpoint
# (a cosine schedule with one warm restart: 60000 steps in all), then eval seeds 0-4, 20 trials each.
task=$1
cd /work/main
export MUJOCO_GL=egl
P="--data runs/bench/v11/play_vision_s1/play --data runs/bench/v11/play_vision_s2/play"
out=runs/downstream/w60k2/$task
.venv/bin/tether learn train $P --task $task --out $out --steps 30000 --head flatten --threads 1 --seed 1 \
    --init runs/downstream/w30k2/$task/dp-play-efficientnet-lite0-flatten --json
mkdir -p runs/downstream/w60k2/logs
for s in 0 1 2 3 4; do
  log=runs/downstream/w60k2/logs/$task-dp-play-warm60k-seed$s.json
  [ -f $log ] || .venv/bin/tether learn eval --ckpt $out --task $task --trials 20 --seed $s --log $log --json
done
echo "done $task"
