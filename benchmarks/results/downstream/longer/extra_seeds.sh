#!/bin/bash
# eval seeds 3 and 4 for the 500- and 1000-attempt play rows (both tasks)
cd /work/main; export MUJOCO_GL=egl
for s in 3 4; do
for task in pineapple-table-bowl bowl-table-shelf; do
for w in w30k2 w30k; do
  tag=$([ $w = w30k2 ] && echo dp-play2runs-30k || echo dp-play-30k)
  log=runs/downstream/extra/$task-$tag-seed$s.json
  [ -f $log ] || .venv/bin/tether learn eval --ckpt runs/downstream/$w/$task/dp-play-efficientnet-lite0-flatten \
      --task $task --trials 20 --seed $s --log $log --json | tail -1
done; done; done
