"""Does a committed trajectory file rebuild its play dataset? ``MUJOCO_GL=egl python
benchmarks/results/play_s19/rerender_check.py trajectories/spread_s1.npz runs/bench/s19/rerender_s1``

Replays every episode of the file in a fresh simulated world (``tether.sim.rerender``) into a new
dataset (resumes: ``rerender`` skips episodes already there) and writes ``rerender_<name>.json`` here:
one row per episode (kept, largest TCP and final object differences from the record, the recorded
label, the simulator's predicates after the replay) and the totals.
"""

import json
import sys
import time
from pathlib import Path

from tether.data.trajectories import load_trajectories
from tether.sim.demos import open_or_create
from tether.sim.rerender import rerender
from tether.sim.world import SimWorld

HERE = Path(__file__).parent


def main() -> None:
    src, out = HERE / sys.argv[1], Path(sys.argv[2])
    items = load_trajectories(src)
    t0, c0 = time.perf_counter(), time.process_time()
    with SimWorld() as world:
        ds = open_or_create(out, world)
        rows = rerender(world, items, ds, lambda t, r: print(t.source["index"], t.episode.task, r.reason,
                                                             f"{r.tcp_error_m * 1e3:.3f} mm", flush=True))
    kept = [r for r in rows if r["kept"]]
    summary = {"source": str(src.relative_to(HERE)), "episodes": len(rows), "kept": len(kept),
               "max_tcp_error_m": max((r["tcp_error_m"] for r in kept), default=None),
               "max_object_error_m": max((r["object_error_m"] for r in kept), default=None),
               "label_and_predicates_agree": sum(r["label"] == r["predicates_success"] for r in rows),
               "wall_s": time.perf_counter() - t0, "cpu_s_main_process": time.process_time() - c0,
               "privileged": True, "rows": rows}
    path = HERE / f"rerender_{src.stem}.json"
    path.write_text(json.dumps(summary, indent=1) + "\n")
    print({k: v for k, v in summary.items() if k != "rows"})


if __name__ == "__main__":
    main()
