"""Pool the per-trial logs of the DP rows on the nineteenth session's spread play runs and compare them with
the earlier rows: ``python benchmarks/results/downstream/s19/pool.py`` (reads committed files only).

Rows: this folder's ``trials/`` (DP on ``../../play_s19/spread_s{1,2}``, dense matcher, and, from
``run_scripted.sh``, on as many scripted demos recorded and trained on the same code; from ``run_demos10.sh``,
on play's 10 demos; from ``run_tether.py``, the Tether policy itself), the twelfth session's DP on the sift
spread runs (``../spread/trials/``) and the scripted rows (``../longer/trials/``), every one at the same
budget and procedure, eval seeds 0-4 x 20 trials unless it says otherwise (the 60000-step DP rows of this
folder also with eval seeds 0-24, from ``more_trials.sh``). Each trial is joined with its distance to the
nearest layout before a play success of that task (fruit and container xy as one 4-vector): the s19 rows and
the scripted rows with the s19 runs' layouts (``../../play_s19/coverage/``; ``coverage_seeds25/`` for eval
seeds 0-24), the s12 rows with theirs. Writes ``pooled.json`` and ``pooled.png`` and prints the table; a row
whose logs are not all there is listed as missing.
"""

import json
import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))
from pooling import (  # noqa: E402  (../pooling.py, shared with the other pool.py)
    compare,
    distance_row,
    failure_kinds,
    load_logs,
    print_comparisons,
    print_distance_table,
    print_failure_table,
    success_bars,
)

RESULTS = HERE.parent.parent
S23 = HERE.parent / "s23" / "trials"
MINE, SPREAD, LONGER = HERE / "trials", HERE.parent / "spread" / "trials", HERE.parent / "longer" / "trials"
S19 = (RESULTS / "play_s19" / "coverage", "spread-s19")
S19_25 = (RESULTS / "play_s19" / "coverage_seeds25", "spread-s19")
S12 = (RESULTS / "play_s12" / "coverage_s1s2", "spread-s1+s2")
PTB, BTS = "pineapple-table-bowl", "bowl-table-shelf"
S5, S25 = (0, 1, 2, 3, 4), tuple(range(25))
WARM, FIRST = "30000 + 30000 steps", "30000 steps"
WARM500 = f"{WARM}, 500 trials (eval seeds 0-24)"
FIRST500 = f"{FIRST}, 500 trials (eval seeds 0-24)"

# the labels of the rows the comparisons below pair up
PLAY, SCRIPTED = "dp-play, s19 spread (dense), {}", "dp-demos{} (scripted, s19 code), {}"
TEN = "dp-demos10 (play's 10 demos, s19 code), {}"


def row(
    task: str,
    label: str,
    folder: Path,
    name: str,
    layouts: tuple[Path, str],
    colour: str,
    which: tuple[int, ...] = S5,
) -> tuple:
    """(task, label, its logs, (coverage folder, run name) its distances refer to, colour)."""
    return task, label, [folder / f"{task}-{name}-seed{s}.json" for s in which], layouts, colour


ROWS = [
    row(PTB, PLAY.format(FIRST), MINE, "dp-spread-30k", S19, "C2"),
    row(PTB, f"dp-play, s12 spread (sift), {FIRST}", SPREAD, "dp-spread-30k", S12, "C6"),
    row(PTB, f"dp-demos156 (scripted), {FIRST} (seeds 0-2)", LONGER, "dp-demos156-30k", S19, "C3", (0, 1, 2)),
    row(PTB, PLAY.format(WARM), MINE, "dp-spread-warm60k", S19, "C2"),
    row(PTB, SCRIPTED.format(154, FIRST), MINE, "dp-demos154-s20-30k", S19, "C1"),
    row(PTB, SCRIPTED.format(154, WARM), MINE, "dp-demos154-s20-warm60k", S19, "C1"),
    row(PTB, f"dp-demos156 (scripted), {WARM}", LONGER, "dp-demos156-warm60k", S19, "C3"),
    row(PTB, TEN.format(FIRST), MINE, "dp-demos10-s21-30k", S19, "C7"),
    row(PTB, TEN.format(WARM), MINE, "dp-demos10-s21-warm60k", S19, "C7"),
    row(PTB, "Tether policy, play's 10 demos (dense), s19 code", MINE, "tether", S19, "C0"),
    row(BTS, PLAY.format(FIRST), MINE, "dp-spread-30k", S19, "C2"),
    row(BTS, f"dp-play, s12 spread (sift), {FIRST}", SPREAD, "dp-spread-30k", S12, "C6"),
    row(BTS, f"dp-demos171 (scripted), {FIRST}", LONGER, "dp-demos171-30k", S19, "C3"),
    row(BTS, PLAY.format(WARM), MINE, "dp-spread-warm60k", S19, "C2"),
    row(BTS, SCRIPTED.format(166, FIRST), MINE, "dp-demos166-s20-30k", S19, "C1"),
    row(BTS, SCRIPTED.format(166, WARM), MINE, "dp-demos166-s20-warm60k", S19, "C1"),
    row(BTS, TEN.format(FIRST), MINE, "dp-demos10-s21-30k", S19, "C7"),
    row(BTS, TEN.format(WARM), MINE, "dp-demos10-s21-warm60k", S19, "C7"),
    row(BTS, "Tether policy, play's 10 demos (dense), s19 code", MINE, "tether", S19, "C0"),
]
# the pineapple 60000-step rows on 500 trials (more_trials.sh: the first 100 and 400 more on the same
# checkpoints); the other rows' checkpoints were lost with runs/ before their 400 more trials ran
ROWS += [
    row(PTB, PLAY.format(WARM500), MINE, "dp-spread-warm60k", S19_25, "C2", S25),
    row(PTB, SCRIPTED.format(154, WARM500), MINE, "dp-demos154-s20-warm60k", S19_25, "C1", S25),
]
# a second training run of both pineapple rows (../s23/replicate.sh: data made again, training seeds
# 10 and 11), on the same 500 scenes, and both runs pooled (1000 trials a row)
RUN2 = ", second training run"
ROWS += [
    row(PTB, PLAY.format(b) + RUN2, S23, f"dp-play-r2-{half}", S19_25, "C9", S25)
    for b, half in ((WARM500, "60k"), (FIRST500, "30k"))
] + [
    row(PTB, SCRIPTED.format(154, b) + RUN2, S23, f"dp-scripted-r2-{half}", S19_25, "C5", S25)
    for b, half in ((WARM500, "60k"), (FIRST500, "30k"))
]
BOTH = ", both training runs (1000 trials)"
LOGS = {r[1]: r[2] for r in ROWS}
ROWS += [
    (PTB, label + BOTH, LOGS[label] + LOGS[label + RUN2], S19_25, colour)
    for label, colour in ((PLAY.format(WARM500), "C2"), (SCRIPTED.format(154, WARM500), "C1"))
]

# play against as many scripted demos on the same code, at each budget
PAIRS = [
    (f"play minus {n} scripted demos, {b}", task, PLAY.format(b), SCRIPTED.format(n, b))
    for task, n in ((PTB, 154), (BTS, 166))
    for b in (FIRST, WARM)
]
PAIRS += [
    (f"play minus 154 scripted demos, {WARM500}", PTB, PLAY.format(WARM500), SCRIPTED.format(154, WARM500)),
    (f"play minus 154 scripted demos, {WARM500}{RUN2}", PTB, PLAY.format(WARM500) + RUN2,
     SCRIPTED.format(154, WARM500) + RUN2),
    (f"play minus 154 scripted demos, {WARM500}{BOTH}", PTB, PLAY.format(WARM500) + BOTH,
     SCRIPTED.format(154, WARM500) + BOTH),
    (f"play minus 154 scripted demos, {FIRST500}{RUN2}", PTB, PLAY.format(FIRST500) + RUN2,
     SCRIPTED.format(154, FIRST500) + RUN2),
]
# play and scripted demos against play's own 10 demos (issue 11: "DP on 10 demos clearly below both")
PAIRS += [
    (f"{what} minus play's 10 demos, {b}", t, label.format(*args, b), TEN.format(b), None)
    for t, n in ((PTB, 154), (BTS, 166))
    for what, label, args in (("play", PLAY, ()), (f"{n} scripted demos", SCRIPTED, (n,)))
    for b in (FIRST, WARM)
]
# how far a second training run moves a row (no target: the spread one training run carries)
RUN_PAIRS = [
    (f"{what}, {WARM500}: second training run minus first", PTB, label + RUN2, label)
    for what, label in (("play", PLAY.format(WARM500)), ("154 scripted demos", SCRIPTED.format(154, WARM500)))
]


def pooled_row(task: str, label: str, logs: list[Path], layouts: tuple[Path, str], colour: str) -> dict:
    """One row: pooled successes with the Wilson interval, per seed, and per distance bin."""
    missing = [p.name for p in logs if not p.is_file()]
    folder, run = layouts
    out: dict = {
        "task": task,
        "row": label,
        "files": [str(p.relative_to(HERE.parent)) for p in logs],
        "colour": colour,
        "distances_to": f"{folder.relative_to(RESULTS)}:{run}",
    }
    if missing:
        return {**out, "missing": missing}
    nearest = json.loads((folder / f"coverage_{task}.json").read_text())["runs"][run]["nearest_per_trial_m"]
    data = load_logs(task, logs)
    return {**out, **distance_row(data, nearest), "failures": failure_kinds(data)}


def main() -> None:
    rows = [pooled_row(*r) for r in ROWS]
    print_distance_table(rows, "(distance bins: to the s19 runs' layouts, except the s12 rows: to theirs)")
    print_failure_table(rows)
    comparisons = [compare(rows, *p) for p in PAIRS]
    print_comparisons(comparisons)
    runs = [compare(rows, *p, margin=None) for p in RUN_PAIRS]
    print("\n| task | second training run against the first | difference | 95 % CI (Newcombe) |")
    print("|---|---|---|---|")
    for c in runs:
        lo, hi = c.get("ci95", (0.0, 0.0))
        cell = "not run yet | " if c.get("missing") else f"{c['difference']:+.2f} | {lo:+.2f} to {hi:+.2f}"
        print(f"| {c['task']} | {c['label']} | {cell} |")
    out = {"rows": rows, "comparisons": comparisons, "training_runs": runs}
    (HERE / "pooled.json").write_text(json.dumps(out, indent=1) + "\n")
    done = [r for r in rows if "missing" not in r]
    if done:
        success_bars(done, HERE / "pooled.png")


if __name__ == "__main__":
    main()
