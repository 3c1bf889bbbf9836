#!/bin/bash
# Twelfth session: Diffusion Policy on the spread-drop-off play runs (../../play_s12/spread_s{1,2},
# 1000 attempts), the same budget and procedure as the demo-spot play rows (../longer/run_warm.sh):
# 30000 steps (seed 0), eval seeds 0-4; then 30000 more warm-started (--init, --seed 1), eval seeds 0-4.
# Resumable: every step skips what is done. Runs on the code that recorded the data (/work/wt/s12),
# so training and evaluation see the same rendering (16 x 10 tessellation; the demo-spot rows were
# trained and evaluated at 28 x 16, ../../sim_speed_s11/).
task=$1
cd /work/main
export MUJOCO_GL=egl
export PYTHONPATH=/work/wt/s12b/src
P="--data runs/bench/s12/play_spread_s1/play --data runs/bench/s12/play_spread_s2/play"
W=runs/downstream/s12
mkdir -p $W/logs
first=$W/spread30k/$task
grep -q '"done": true' $first/progress.json 2>/dev/null || .venv/bin/tether learn train $P --task $task \
    --out $first --steps 30000 --head flatten --threads 1 --json
for s in 0 1 2 3 4; do
  log=$W/logs/$task-dp-spread-30k-seed$s.json
  [ -f $log ] || .venv/bin/tether learn eval --ckpt $first --task $task --trials 20 --seed $s --log $log --json
done
second=$W/spread60k/$task
grep -q '"done": true' $second/progress.json 2>/dev/null || .venv/bin/tether learn train $P --task $task \
    --out $second --steps 30000 --head flatten --threads 1 --seed 1 --init $first --json
for s in 0 1 2 3 4; do
  log=$W/logs/$task-dp-spread-warm60k-seed$s.json
  [ -f $log ] || .venv/bin/tether learn eval --ckpt $second --task $task --trials 20 --seed $s --log $log --json
done
echo "done $task"
