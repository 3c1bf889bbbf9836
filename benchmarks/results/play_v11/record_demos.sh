#!/bin/bash
# the noisy scene's 10 scripted demos per play task, seed 0, on the frozen v10 code, in the policy table's column order
cd /work/wt/bench-v10 && export PYTHONPATH=$PWD/src MUJOCO_GL=egl
exec /work/main/.venv/bin/python - <<'PY'
import time
from tether.sim.demos import ensure_demos
for t in ["pineapple-table-shelf", "pineapple-shelf-table", "pineapple-table-bowl", "pineapple-bowl-table", "bowl-table-shelf", "bowl-shelf-table"]:
    t0 = time.time()
    r = ensure_demos(t, 10, 0, "/work/main/runs/bench/v10/demos")
    print(t, r, f"{time.time()-t0:.0f}s", flush=True)
PY
