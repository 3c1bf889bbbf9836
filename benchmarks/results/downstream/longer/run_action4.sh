#!/bin/bash
# Eleventh session: the 60000-step pineapple play checkpoint executing 4 actions per chunk instead of 8
# (twice the replanning, same weights), eval seeds 0-4, 20 trials each.
cd /work/main
export MUJOCO_GL=egl
export PYTHONPATH=/work/wt/s11/src  # the play rows' code (9666cb0, a worktree); see run_warm_demos.sh
task=${1:-pineapple-table-bowl}
mkdir -p runs/downstream/s11/logs
for s in 0 1 2 3 4; do
  log=runs/downstream/s11/logs/$task-dp-play-warm60k-act4-seed$s.json
  [ -f $log ] || .venv/bin/tether learn eval --ckpt runs/downstream/w60k2/$task --task $task --trials 20 --seed $s \
      --action-steps 4 --log $log --json
done
echo "done act4 $task"
