"""Play speed of finished runs, comparable across code versions: per attempt and per control step.

    python benchmarks/play_rate.py NAME=RUN_DIR [NAME=RUN_DIR ...] [--json OUT.json]

RUN_DIR is a play run folder (its ``play_log.jsonl`` and its ``play/`` dataset, or the dataset
given as RUN_DIR:DATASET_DIR). Two runs of different code record different demos and so execute
plans of different lengths; seconds per control step (an attempt's wall time over its episode's
frame count) compares the code, seconds per attempt the throughput. The first attempt is left
out (it carries the run's set-up). Prints a table and writes JSON with the per-attempt rows.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq


def episode_lengths(dataset: Path) -> dict[int, int]:
    """episode index -> frames, from the LeRobot v3 episode metadata (any tether version)."""
    out: dict[int, int] = {}
    for f in sorted((dataset / "meta" / "episodes").glob("chunk-*/*.parquet")):
        t = pq.read_table(f, columns=["episode_index", "length"]).to_pydict()
        out.update(zip(t["episode_index"], t["length"], strict=True))
    return out


def run_rows(log: Path, dataset: Path) -> list[dict[str, float]]:
    lens = episode_lengths(dataset)
    rows = []
    for line in log.read_text().splitlines()[1:]:
        r = json.loads(line)
        ep = r.get("episode")
        if ep is None or ep not in lens:
            continue
        rows.append({"attempt": r.get("attempt", len(rows) + 1), "wall_s": float(r["wall_s"]),
                     "frames": lens[ep]})
    return rows


def summary(rows: list[dict[str, float]]) -> dict[str, float]:
    walls = np.array([r["wall_s"] for r in rows])
    per = np.array([r["wall_s"] / r["frames"] for r in rows])
    half = 1.96 * per.std(ddof=1) / np.sqrt(len(per)) if len(per) > 1 else float("nan")
    return {"attempts": len(rows), "frames_per_attempt": float(np.mean([r["frames"] for r in rows])),
            "s_per_attempt": float(walls.mean()), "attempts_per_hour": 3600.0 / float(walls.mean()),
            "ms_per_step": 1e3 * float(per.mean()), "ms_per_step_ci95": 1e3 * float(half)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", help="NAME=RUN_DIR or NAME=RUN_DIR:DATASET_DIR")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    out = {}
    print("| run | attempts | frames/attempt | s/attempt | attempts/h | ms per step (95 % CI) |")
    print("|---|---|---|---|---|---|")
    for spec in args.runs:
        name, _, where = spec.partition("=")
        run, _, ds = where.partition(":")
        rows = run_rows(Path(run) / "play_log.jsonl", Path(ds) if ds else Path(run) / "play")
        if not rows:
            raise SystemExit(f"{name}: no executed attempts with episodes in {run}")
        s = summary(rows)
        out[name] = {**s, "run": run, "rows": rows}
        print(f"| {name} | {s['attempts']} | {s['frames_per_attempt']:.0f} | {s['s_per_attempt']:.2f} | "
              f"{s['attempts_per_hour']:.0f} | {s['ms_per_step']:.1f} ± {s['ms_per_step_ci95']:.1f} |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
