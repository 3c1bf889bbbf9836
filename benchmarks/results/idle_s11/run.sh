#!/bin/bash
# Eleventh session's idle window: the Diffusion Policy trainings and evaluations (process groups
# given as arguments) are paused with SIGSTOP, the checks below run one after another on the
# otherwise idle machine, then everything is resumed with SIGCONT (also on any exit).
set -u
cd /work/main
export MUJOCO_GL=egl OMP_WAIT_POLICY=PASSIVE
R=benchmarks/results/idle_s11
T=/tmp/idle_s11
trap 'for g in "$@"; do kill -CONT -- -$g; done' EXIT
for g in "$@"; do kill -STOP -- -$g; done
sleep 3
mkdir -p $T
{ date -u; uptime; ps -eo pcpu,pid,stat,cmd --sort=-pcpu | head -8; } > $R/machine_before.txt
# issue 15: sim speed with the scene's tessellation (16x10), then MuJoCo's default (28x16), same code
for tess in 16x10 28x16; do
  .venv/bin/python benchmarks/sim_speed.py --scenes play,challenge --seeds 0 --tessellation $tess --out $T/speed_$tess 2>&1 | tail -14
  cp $T/speed_$tess/sim_speed.json $R/sim_speed_$tess.json
  uptime
done
# issue 12: decision latency, 10 demos, 10 scenes; empty feature cache (cold), then again (disk)
for spec in sift sift:coarse_color=gray:refine_radius=2 sift:coarse_color=gray:refine_radius=2:coarse_candidates=1; do
  tag=$(echo $spec | tr ':=' '-.' | tr '_' '.')
  rm -rf $T/cache_$tag
  for phase in cold disk; do
    .venv/bin/python benchmarks/policy_latency.py --demos runs/bench/v10/demos --backend $spec --scenes 10 \
        --feature-cache $T/cache_$tag --tag ${tag}_${phase}_r1 --out $R 2>&1 | tail -3
  done
  uptime
done
.venv/bin/python benchmarks/policy_latency.py --summarize $R | tail -12
{ date -u; uptime; } > $R/machine_after.txt
# issue 14: the policy table (tether + sift, 10 demos, 6 tasks x 5 trials) on 1 worker, then on 2 Ray
# workers with every cell at once (a worker keeping to its cell), each on a fresh copy of the demos
# without their caches (empty), then again on the same copies (warm caches)
for w in 1 2; do
  rm -rf $T/scale/w$w; mkdir -p $T/scale/w$w/demos
  cp -r runs/bench/v10/demos/data runs/bench/v10/demos/meta runs/bench/v10/demos/videos $T/scale/w$w/demos/
done
for pass in empty warm; do
  for w in 1 2; do
    .venv/bin/python benchmarks/scale.py --out $T/scale/w$w --parts table --workers $w --trials 5 \
        --results $R/scale_$pass 2>&1 | grep -v Warn | tail -3
    uptime
  done
done
{ date -u; uptime; } > $R/machine_after.txt
