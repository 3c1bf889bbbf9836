#!/bin/bash
# Eleventh session: the bowl-table-shelf scripted-demo row with as many demos as both play runs have
# bowl successes (171): the 85 demos of seed 0 plus 86 of seed 1, 30000 steps as the play row's
# first cycle (run_warm.sh-style warm restart to 60000 later), then eval seeds 0-4, 20 trials each.
cd /work/main
export MUJOCO_GL=egl
export PYTHONPATH=/work/wt/s11/src  # the play rows' code (9666cb0, a worktree); see run_warm_demos.sh
task=bowl-table-shelf
[ -d runs/downstream/demos/$task+s1/meta ] && grep -q '"successes": 86' runs/downstream/demos/record_bowl_s1.log 2>/dev/null || \
  .venv/bin/tether demos record --task $task --num 86 --seed 1 --out runs/downstream/demos/$task+s1 --json \
    > runs/downstream/demos/record_bowl_s1.log 2>&1
out=runs/downstream/s11/dp-demos171-30k
grep -q '"done": true' $out/progress.json 2>/dev/null || .venv/bin/tether learn train --data runs/downstream/demos/$task --data runs/downstream/demos/$task+s1 --task $task \
    --out $out --steps 30000 --encoder efficientnet-lite0 --head flatten --threads 1 --json
mkdir -p runs/downstream/s11/logs
for s in 0 1 2 3 4; do
  log=runs/downstream/s11/logs/$task-dp-demos171-30k-seed$s.json
  [ -f $log ] || .venv/bin/tether learn eval --ckpt $out --task $task --trials 20 --seed $s --log $log --json
done
echo "done demos171"
