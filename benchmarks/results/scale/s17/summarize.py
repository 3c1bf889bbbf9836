"""The seventeenth session's play passes side by side, with the steal time of each part.

    python benchmarks/results/scale/s17/summarize.py   # prints the table, writes passes.json

Passes D and E record their steal time themselves (scale.py's ``steal_cpu_s``). For passes A-C it
is read off ``procstat.log`` (/proc/stat every 30 s, from 20:45:24 UTC; pass A's play parts ran
before it started, so theirs is unknown) over each part's window, which is its end (the time its
results file was written, below) minus its ``end_to_end_s``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

HERE = Path(__file__).resolve().parent
TICK = os.sysconf("SC_CLK_TCK")
CORES = 2
# pass -> (results folder, order run, {workers: end of the part, epoch s}); ends from file times
PASSES = {
    "A": (HERE, "2,1", {"2": None, "1": None}),  # 20:33-20:45 UTC, before procstat.log
    "B": (HERE / "passB", "1,2", {"1": 1798147027, "2": 1798147397}),
    "C": (HERE / "passC", "2,1", {"2": 1798147693, "1": 1798148044}),
    "D": (HERE / "passD", "1,2", {}),
    "E": (HERE / "passE", "2,1", {}),
}


def steal_log() -> list[tuple[int, float]]:
    rows = []
    for line in (HERE / "procstat.log").read_text().splitlines():
        f = line.split()
        rows.append((int(f[0]), int(f[9]) / TICK))
    return rows


def steal_share(rows: list[tuple[int, float]], start: float, end: float) -> float | None:
    """Steal over the 30-s samples inside [start, end], as a share of the cores' time."""
    inside = [r for r in rows if start - 15 <= r[0] <= end + 15]
    if len(inside) < 2 or rows[0][0] > start:
        return None
    (t0, s0), (t1, s1) = inside[0], inside[-1]
    return (s1 - s0) / (CORES * (t1 - t0))


def pass_row(name: str, folder: Path, order: str, ends: dict[str, int | None],
             rows: list[tuple[int, float]]) -> dict | None:
    """One pass's two play parts: rates, CPU per attempt and steal share (None without results)."""
    path = folder / "scale.json"
    if not path.exists():
        return None
    play = json.loads(path.read_text())["play"]
    row = {"pass": name, "order": order}
    for w in ("1", "2"):
        r = play.get(w)
        if r is None:
            continue
        if r.get("steal_cpu_s") is not None:
            share = r["steal_cpu_s"] / (CORES * r["part_wall_s"])
        elif ends.get(w) is not None:
            share = steal_share(rows, ends[w] - r["end_to_end_s"], ends[w])
        else:
            share = None
        row[f"w{w}"] = {"attempts_per_hour_end_to_end": r["attempts_per_hour_end_to_end"],
                        "attempts_per_hour_from_ready": r["attempts_per_hour_from_ready"],
                        "true_successes": r["true_successes"], "attempts": r["attempts"],
                        "cpu_s_per_attempt": (r["driver_cpu_s_per_attempt"]
                                              + r["worker_cpu_s_per_attempt"]),
                        "driver_cpu_s_per_attempt": r["driver_cpu_s_per_attempt"],
                        "steal_share": share}
    if "w1" in row and "w2" in row:
        row["speedup_end_to_end"] = (row["w2"]["attempts_per_hour_end_to_end"]
                                     / row["w1"]["attempts_per_hour_end_to_end"])
    return row


def main() -> None:
    rows = steal_log()
    out = [r for name, (folder, order, ends) in PASSES.items()
           if (r := pass_row(name, folder, order, ends, rows)) is not None]

    def pct(x: float | None) -> str:
        return "?" if x is None else f"{100 * x:.0f} %"

    print("| pass | order | 1 worker /h | steal | 2 workers /h | steal | speed-up | CPU-s/attempt 1 / 2 | "
          "driver CPU-s (2) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in out:
        a, b = r.get("w1"), r.get("w2")
        if a is None or b is None:
            continue
        cells = [r["pass"], r["order"], f"{a['attempts_per_hour_end_to_end']:.0f}", pct(a["steal_share"]),
                 f"{b['attempts_per_hour_end_to_end']:.0f}", pct(b["steal_share"]),
                 f"{r['speedup_end_to_end']:.2f}×",
                 f"{a['cpu_s_per_attempt']:.2f} / {b['cpu_s_per_attempt']:.2f}",
                 f"{b['driver_cpu_s_per_attempt']:.2f}"]
        print("| " + " | ".join(cells) + " |")
    (HERE / "passes.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
