"""What 2 workers can give on 2 cores, pass by pass: the s17 passes and this session's F and G.

    python benchmarks/results/scale/s18/ceiling.py   # prints the table, writes ceiling.json

One world in one process keeps u1 = C1 x R1 / 3600 cores busy (C: CPU-s per attempt, R: attempts
per hour from the loop being ready). Two workers can keep at most the 2 cores busy, so their rate is
at most 2 x 3600 / C2 and the speed-up at most (2 / u1) x (C1 / C2). The measured speed-up is end to
end, as in the README.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "s17"))
sys.path.insert(0, str(HERE.parents[2]))  # benchmarks/
from summarize import CORES, PASSES, pass_row, steal_log  # noqa: E402

from scale import BUSY_SHARE  # noqa: E402

OURS = {"F": (HERE / "passF", "1,2", {}), "G": (HERE / "passG", "2,1", {})}


def main() -> None:
    log = steal_log()
    rows = [r for name, (folder, order, ends) in {**PASSES, **OURS}.items()
            if (r := pass_row(name, folder, order, ends, log)) is not None and "speedup_end_to_end" in r]
    print("| pass | steal 1 / 2 | cores busy, 1 / 2 workers | CPU-s per attempt 1 / 2 | ceiling | measured |")
    print("|---|---|---|---|---|---|")
    out = []
    for r in rows:
        a, b = r["w1"], r["w2"]
        u1 = a["cpu_s_per_attempt"] * a["attempts_per_hour_from_ready"] / 3600
        u2 = b["cpu_s_per_attempt"] * b["attempts_per_hour_from_ready"] / 3600
        ceiling = CORES / u1 * a["cpu_s_per_attempt"] / b["cpu_s_per_attempt"]
        steal = [a["steal_share"], b["steal_share"]]
        clean = all(s is not None and s <= BUSY_SHARE for s in steal)
        out.append({"pass": r["pass"], "u1": u1, "u2": u2, "ceiling": ceiling,
                    "speedup_end_to_end": r["speedup_end_to_end"], "steal": steal, "clean": clean})
        st = " / ".join("?" if s is None else f"{100 * s:.0f} %" for s in steal)
        print(f"| {r['pass']}{'' if clean else ' (not clean)'} | {st} | {u1:.2f} / {u2:.2f} | "
              f"{a['cpu_s_per_attempt']:.2f} / {b['cpu_s_per_attempt']:.2f} | {ceiling:.2f}× | "
              f"{r['speedup_end_to_end']:.2f}× |")
    clean = [o for o in out if o["clean"]]
    if clean:
        gm = math.exp(sum(math.log(o["speedup_end_to_end"]) for o in clean) / len(clean))
        print(f"\nclean passes ({', '.join(o['pass'] for o in clean)}): geometric mean speed-up {gm:.2f}×, "
              f"ceiling {min(o['ceiling'] for o in clean):.2f}-{max(o['ceiling'] for o in clean):.2f}×")
    (HERE / "ceiling.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
