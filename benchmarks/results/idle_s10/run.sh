#!/bin/bash
# Tenth session's idle window: the two DP trainings (process groups given as arguments) are paused
# with SIGSTOP, the latency and speed checks of issues 11, 12 and 15 run one after another on the
# otherwise idle machine, then the trainings are resumed with SIGCONT (also on any exit).
# /tmp/sift-speed/demos = a copy of runs/bench/v10/demos (videos symlinked), so feature caches
# do not land in it.
set -u
cd /work/main
export MUJOCO_GL=egl OMP_WAIT_POLICY=PASSIVE
R=benchmarks/results/idle_s10
trap 'for g in "$@"; do kill -CONT -- -$g; done' EXIT
for g in "$@"; do kill -STOP -- -$g; done
sleep 3
{ date -u; uptime; ps -eo pcpu,pid,cmd --sort=-pcpu | head -5; } > $R/machine_before.txt
# issue 12: sift decision latency, 10 demos, 10 scenes; empty feature cache (cold), then the same again (disk)
rm -rf /tmp/idle_s10/cache
for cache in cold disk; do
  .venv/bin/python benchmarks/policy_latency.py --demos /tmp/sift-speed/demos --backend sift --scenes 10 \
      --feature-cache /tmp/idle_s10/cache --tag _idle_s10_$cache --out $R 2>&1 | tail -2
  uptime
done
# issue 11: DP inference per 8-action chunk, the 1000-attempt checkpoints, 6 trials of eval seed 0
for t in pineapple-table-bowl bowl-table-shelf; do
  .venv/bin/tether learn eval --ckpt runs/downstream/w30k2/$t/dp-play-efficientnet-lite0-flatten --task $t \
      --trials 6 --seed 0 --log $R/dp_latency_$t-2runs-30k.json --json | tail -1
  uptime
done
# issue 15: sim speed, play and challenge scenes
.venv/bin/python benchmarks/sim_speed.py --scenes play,challenge --seeds 0 --out /tmp/idle_s10/speed 2>&1 | tail -12
cp /tmp/idle_s10/speed/*.json $R/
{ date -u; uptime; } > $R/machine_after.txt
