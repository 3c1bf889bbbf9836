#!/bin/bash
# Twentieth session: the scripted-demo comparison rows again, on the code the s19 play rows ran on
# (worktree /work/wt/s19 = 9cd7b50), so that play and scripted demos differ only in their data. As
# many demos as the s19 play runs' successes of the task (N0 of seed 0 plus N1 of seed 1), then the
# play rows' procedure (run.sh): 30000 steps (seed 0), eval seeds 0-4 x 20; 30000 more warm-started
# (--init, --seed 1), eval seeds 0-4.
# Usage: run_scripted.sh TASK N0 N1   (pineapple-table-bowl 77 77; bowl-table-shelf 83 83; resumable)
task=$1; n0=$2; n1=$3; n=$((n0 + n1))
cd /work/main
export MUJOCO_GL=egl PYTHONPATH=/work/wt/s19/src
T=/work/main/.venv/bin/tether
W=runs/downstream/s20
mkdir -p $W/logs $W/demos
for s in 0 1; do
  d=$W/demos/$task+s$s; num=$([ $s = 0 ] && echo $n0 || echo $n1)
  [ -f $d.done ] || { rm -rf $d; $T demos record --task $task --num $num --seed $s --out $d --json \
      > $d.log 2>&1 && touch $d.done; } || exit 1
done
D="--data $W/demos/$task+s0 --data $W/demos/$task+s1"
first=$W/demos${n}-30k/$task
grep -q '"done": true' $first/progress.json 2>/dev/null || $T learn train $D --task $task \
    --out $first --steps 30000 --head flatten --threads 1 --json || exit 1
for s in 0 1 2 3 4; do
  log=$W/logs/$task-dp-demos$n-s20-30k-seed$s.json
  [ -f $log ] || $T learn eval --ckpt $first --task $task --trials 20 --seed $s --log $log --json || exit 1
done
second=$W/demos${n}-60k/$task
grep -q '"done": true' $second/progress.json 2>/dev/null || $T learn train $D --task $task \
    --out $second --steps 30000 --head flatten --threads 1 --seed 1 --init $first --json || exit 1
for s in 0 1 2 3 4; do
  log=$W/logs/$task-dp-demos$n-s20-warm60k-seed$s.json
  [ -f $log ] || $T learn eval --ckpt $second --task $task --trials 20 --seed $s --log $log --json || exit 1
done
echo "done $task"
