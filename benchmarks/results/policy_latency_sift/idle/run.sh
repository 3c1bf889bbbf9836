#!/bin/bash
# Paths as run: /tmp/lead/base = `git worktree add /tmp/lead/base ba16621`; /tmp/sift-speed/demos =
# a copy of runs/bench/v10/demos (videos symlinked) so the feature caches do not land in it.
# idle-machine sift latency, base (ba16621) vs now, interleaved; empty feature cache (cold) then the same again (disk)
export MUJOCO_GL=egl OMP_WAIT_POLICY=PASSIVE
for r in 1 2; do
  for code in base new; do
    if [ $code = base ]; then SRC=/tmp/lead/base; else SRC=/work/main; fi
    rm -rf /tmp/lead/idle/cache_${code}_r$r
    for cache in cold disk; do
      cd $SRC && PYTHONPATH=$SRC/src /work/main/.venv/bin/python /work/main/benchmarks/policy_latency.py --demos /tmp/sift-speed/demos \
        --backend sift --scenes 10 --feature-cache /tmp/lead/idle/cache_${code}_r$r --tag _idle_${code}_${cache}_r$r --out /tmp/lead/idle 2>&1 | tail -2
      uptime
    done
  done
done
