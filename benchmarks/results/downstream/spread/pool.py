"""Pool the per-trial logs of the DP rows on spread-drop-off play data and compare them with the
earlier rows: ``python benchmarks/results/downstream/spread/pool.py`` (reads committed files only).

Rows: this folder's ``trials/`` (DP on the two spread play runs, ``../../play_s12/``) and, for
comparison, ``../longer/trials/`` (DP on the two demo-spot play runs and on as many scripted
demos, same budget and procedure). Every row is eval seeds 0-4 x 20 trials unless it says otherwise.
Success per trial is joined with that trial's distance to the nearest play layout
(``../../play_s12/coverage_s1s2/``: fruit and container xy as one 4-vector): the spread rows with
the spread runs' layouts, the demo-spot rows with the demo-spot runs', and the scripted rows with
the spread runs' (a control: how hard the layouts far from spread play are). Writes ``pooled.json``
and ``pooled.png`` and prints the tables; a row whose logs are not all there is listed as missing.
"""

import json
import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))
from pooling import distance_row, load_logs, print_distance_table, success_bars  # noqa: E402  (../pooling.py, shared with ../longer/pool.py)

LONGER = HERE.parent / "longer" / "trials"
COVERAGE = HERE.parent.parent / "play_s12" / "coverage_s1s2"
PTB, BTS = "pineapple-table-bowl", "bowl-table-shelf"
S5 = (0, 1, 2, 3, 4)
SPREAD, SPOTS = "spread-s1+s2", "demo-spots-s1+s2"  # the play layouts a row's trial distances refer to
WARM, FIRST = "30000 + 30000 steps", "30000 steps"


def row(
    task: str, label: str, folder: Path, name: str, layouts: str, colour: str, which: tuple[int, ...] = S5
) -> tuple[str, str, list[Path], str, str]:
    """(task, label, its logs, which play layouts its trials' distances refer to, colour)."""
    return task, label, [folder / f"{task}-{name}-seed{s}.json" for s in which], layouts, colour


MINE = HERE / "trials"
ROWS = [
    row(PTB, f"dp-play, spread drop-offs, {WARM}", MINE, "dp-spread-warm60k", SPREAD, "C6"),
    row(PTB, f"dp-play, demo spots, {WARM}", LONGER, "dp-play2runs-warm60k", SPOTS, "C0"),
    row(PTB, f"dp-demos156 (scripted), {WARM}", LONGER, "dp-demos156-warm60k", SPREAD, "C3"),
    row(PTB, f"dp-play, spread drop-offs, {FIRST}", MINE, "dp-spread-30k", SPREAD, "C6"),
    row(PTB, f"dp-play, demo spots, {FIRST}", LONGER, "dp-play2runs-30k", SPOTS, "C0"),
    row(
        PTB,
        f"dp-demos156 (scripted), {FIRST} (seeds 0-2)",
        LONGER,
        "dp-demos156-30k",
        SPREAD,
        "C3",
        (0, 1, 2),
    ),
    row(BTS, f"dp-play, spread drop-offs, {FIRST}", MINE, "dp-spread-30k", SPREAD, "C6"),
    row(BTS, f"dp-play, demo spots, {FIRST}", LONGER, "dp-play2runs-30k", SPOTS, "C0"),
    row(BTS, f"dp-demos171 (scripted), {FIRST}", LONGER, "dp-demos171-30k", SPREAD, "C3"),
    row(BTS, f"dp-play, spread drop-offs, {WARM}", MINE, "dp-spread-warm60k", SPREAD, "C6"),
    row(BTS, f"dp-play, demo spots, {WARM}", LONGER, "dp-play2runs-warm60k", SPOTS, "C0"),
]


def pooled_row(task: str, label: str, logs: list[Path], layouts: str, colour: str) -> dict:
    """One row: pooled successes with the Wilson interval, per seed, and per distance bin."""
    missing = [p.name for p in logs if not p.is_file()]
    out: dict = {
        "task": task,
        "row": label,
        "files": [str(p.relative_to(HERE.parent)) for p in logs],
        "colour": colour,
        "distances_to": layouts,
    }
    if missing:
        return {**out, "missing": missing}
    runs = json.loads((COVERAGE / f"coverage_{task}.json").read_text())["runs"]
    nearest = runs[layouts]["nearest_per_trial_m"]
    return {**out, **distance_row(load_logs(task, logs), nearest)}


def main() -> None:
    rows = [pooled_row(*r) for r in ROWS]
    (HERE / "pooled.json").write_text(json.dumps({"rows": rows}, indent=1) + "\n")
    print_distance_table(
        rows, "(distance bins: to the spread runs' layouts, except the demo-spot rows: to theirs)"
    )

    done = [r for r in rows if "missing" not in r]
    if done:
        success_bars(done, HERE / "pooled.png")


if __name__ == "__main__":
    main()
