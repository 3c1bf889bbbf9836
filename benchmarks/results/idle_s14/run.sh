#!/bin/bash
# Fourteenth session's idle window (a fresh machine, nothing else running): decision latency of
# the dense matcher against sift on the same code, one after another, each from an empty feature
# cache (cold: demos never seen before), then again in a new process (disk).
set -u
cd /work/main
export MUJOCO_GL=egl OMP_WAIT_POLICY=PASSIVE
R=benchmarks/results/idle_s14
T=/tmp/idle_s14
mkdir -p $T
{ date -u; uptime; ps -eo pcpu,pid,stat,cmd --sort=-pcpu | head -8; } > $R/machine_before.txt
for round in 1 2; do
  for spec in dense sift; do
    rm -rf $T/cache_${spec}_r$round
    for phase in cold disk; do
      .venv/bin/python benchmarks/policy_latency.py --demos runs/bench/v10/demos --backend $spec --scenes 10 \
          --feature-cache $T/cache_${spec}_r$round --tag ${spec}_${phase}_r$round --out $R 2>&1 | tail -3
    done
    uptime
  done
done
.venv/bin/python benchmarks/policy_latency.py --summarize $R | tail -12
{ date -u; uptime; } > $R/machine_after.txt
