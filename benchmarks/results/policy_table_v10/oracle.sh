#!/bin/bash
# tether + oracle (+ cross-view oracle), 10 demos, the six play tasks, noisy scene, frozen v10 code; PART a|b = three columns each
cd /work/wt/bench-v10 && export PYTHONPATH=$PWD/src MUJOCO_GL=egl
case "$1" in
  a) cols=pineapple-table-shelf,pineapple-shelf-table,pineapple-table-bowl ;;
  b) cols=pineapple-bowl-table,bowl-table-shelf,bowl-shelf-table ;;
  *) echo "usage: $0 a|b"; exit 2 ;;
esac
exec nice -n 5 /work/main/.venv/bin/python benchmarks/policy_table.py --backends oracle --num-demos 10 --columns $cols \
  --baselines "" --cross-view oracle --demos /work/main/runs/bench/v10/demos --out /work/main/runs/bench/v10/oracle10_$1
