#!/bin/bash
# Eleventh session: the scripted-demo row at the play rows' budget. dp-demos156 (78 + 78 scripted
# pineapple demos, 30000 steps, eighth session) gets 30000 more steps warm-started from its finished
# weights, exactly as run_warm.sh does for the play rows, then eval seeds 0-4, 20 trials each.
cd /work/main
export MUJOCO_GL=egl
# the code the play rows were trained and evaluated with (9666cb0, a worktree), so that later
# changes to the renderer in the main checkout do not reach these trials
export PYTHONPATH=/work/wt/s11/src
task=pineapple-table-bowl
D="--data runs/downstream/demos/pineapple-table-bowl --data runs/downstream/demos/pineapple-table-bowl+s1"
out=runs/downstream/s11/dp-demos156-warm60k
# a finished run (progress.json done) is left as it is; a killed one resumes
grep -q '"done": true' $out/progress.json 2>/dev/null || .venv/bin/tether learn train $D --task $task --out $out --steps 30000 --encoder efficientnet-lite0 --head flatten \
    --threads 1 --seed 1 --init runs/downstream/s8/dp-demos156-30k --json
mkdir -p runs/downstream/s11/logs
for s in 0 1 2 3 4; do
  log=runs/downstream/s11/logs/$task-dp-demos156-warm60k-seed$s.json
  [ -f $log ] || .venv/bin/tether learn eval --ckpt $out --task $task --trials 20 --seed $s --log $log --json
done
echo "done demos156"
