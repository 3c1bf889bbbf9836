"""The real-robot kit against the stand-ins it is tested on: what issue 13's "done when" asks.

    python benchmarks/robot_kit.py --out runs/bench/robot_kit [--seeds 5] [--plans 5] [--skip-franka]

* Calibration on boards the simulator renders (``tether calibrate`` procedures, the simulator in the
  person's role), judged against the simulator's true cameras: focal length error (%), principal
  point (px), reprojection RMS (px), and camera pose error (mm, deg) for extrinsics from a board at
  known poses and for hand-eye with the board in the gripper. One trial per seed and camera: the
  seed moves the intrinsics views, jitters the known board placements and picks the hand-eye poses.
  Intrinsics are solved with lens distortion (the default) and, as a second row, without.
* Franka tracking against franky-sim (MuJoCo), in a private network namespace: warped plans of
  scripted demos recorded in the simulated world (one per seed, every waypoint shifted by a random
  displacement) streamed through ``FrankaWorld``; tracking error of the TCP against the target one
  tick earlier (mean, p95, max over the plan) and where it settled against the last target.
* The reflex fault stop: a reflex injected into franky-sim mid-plan; ticks until the plan stopped,
  joint drift after the stop, and the aborted episode re-read whole from the dataset.

Every trial is one line in ``<out>/trials.jsonl`` (resumable: a rerun skips trials already there);
the summary (means with a 95 % t-interval over trials) goes to ``<out>/summary.json`` and a table
to stdout. Wall-clock times are not targets here: franky-sim runs slower than real time on a busy
host, and every motion is paced on the robot's own clock.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
BOARD = ("6x4", 0.07, 0.052, "DICT_4X4_50")
CAMERAS = ("left", "right")
console = Console()


def t95(values: list[float]) -> dict[str, float]:
    """Mean and the half-width of its 95 % t-interval (n - 1 degrees of freedom)."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if v.size == 0:
        return {"n": 0, "mean": float("nan"), "ci95": float("nan"), "max": float("nan")}
    if v.size == 1:
        return {"n": 1, "mean": float(v[0]), "ci95": float("nan"), "max": float(v[0])}
    from scipy.stats import t

    half = float(t.ppf(0.975, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))
    return {"n": int(v.size), "mean": float(v.mean()), "ci95": half, "max": float(v.max())}


def load_trials(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def append_trial(path: Path, row: dict[str, Any]) -> None:
    with path.open("a") as f:
        f.write(json.dumps(row, default=float) + "\n")


# --- calibration -------------------------------------------------------------------------------


def calibration_trial(seed: int) -> list[dict[str, Any]]:
    """One seed: intrinsics (with and without distortion), known-board and hand-eye, per camera."""
    from tether.calibration.procedure import (
        hand_eye_poses,
        hand_eye_views,
        intrinsics,
        known_board,
        solve_hand_eye,
    )
    from tether.calibration.solve import pose_error
    from tether.cli_robot import SIM_BOARD_POSES, _parse_pose, _spec
    from tether.sim.charuco import SimBoard, config_of
    from tether.sim.config import load_config
    from tether.sim.world import SimWorld

    spec = _spec(*BOARD)
    rng = np.random.default_rng([seed, 7])
    base = load_config()
    rows: list[dict[str, Any]] = []
    with SimWorld(replace(base, charuco=config_of(spec, mount="table"))) as w:
        truth = {c: w.calibration(c) for c in CAMERAS}
        lenses = {}
        for dist in (True, False):
            for c in CAMERAS:
                r = intrinsics(w, c, spec, SimBoard(w, seed=seed), views=12, distortion=dist)
                K = r.K
                row = {"kind": "intrinsics", "distortion": dist, "seed": seed, "camera": c,
                       "focal_pct": float(100 * np.abs(np.diag(K)[:2] / np.diag(truth[c].K)[:2] - 1).max()),
                       "principal_px": float(np.abs(K[:2, 2] - truth[c].K[:2, 2]).max()),
                       "rms_px": r.rms, "views_used": len(r.used)}
                rows.append(row)
                if dist:
                    lenses[c] = (r.K, r.distortion)
        poses = []
        for p in SIM_BOARD_POSES:  # the default placements, each moved up to 3 cm and turned up to 8 deg
            T = _parse_pose(p)
            d = rng.uniform(-1, 1, 3) * [0.03, 0.03, 0.0]
            yaw = np.radians(rng.uniform(-8, 8))
            c_, s_ = np.cos(yaw), np.sin(yaw)
            turn = np.eye(4)
            turn[:2, :2] = [[c_, -s_], [s_, c_]]
            T = T @ turn
            T[:3, 3] += d
            poses.append(T)
        res = known_board(w, list(CAMERAS), spec, SimBoard(w), poses, lenses)
        for c, r in res.items():
            dt, dr = pose_error(r.world_from_camera, truth[c].world_from_camera)
            rows.append({"kind": "known-board", "seed": seed, "camera": c, "position_mm": 1000 * dt,
                         "rotation_deg": dr, "rms_px": r.rms, "views_used": len(r.used)})
    width, height = spec.size
    held = config_of(spec, mount="gripper", position=(-width / 2, -height / 2, 0.10), rpy=(0, 0, 0))
    with SimWorld(replace(base, charuco=held)) as w:
        taken = hand_eye_views(w, list(CAMERAS), spec, SimBoard(w),
                               hand_eye_poses((0.45, 0.0, 0.30), 12, tilt_deg=20, seed=seed))
        for c, r in solve_hand_eye(taken, lenses).items():
            dt, dr = pose_error(r.world_from_camera, truth[c].world_from_camera)
            rows.append({"kind": "hand-eye", "seed": seed, "camera": c, "position_mm": 1000 * dt,
                         "rotation_deg": dr, "rms_px": r.rms, "views_used": len(r.used)})
    return rows


# --- franky-sim --------------------------------------------------------------------------------


def franka_trials(n_plans: int, seed: int, log: Path) -> dict[str, Any]:
    """Record demos in sim, warp them, and run them (and the fault scenario) against franky-sim."""
    sys.path.insert(0, str(ROOT / "tests"))
    from test_robot_franka import make_cell  # the cell the tests use: OpenCV file cameras, FR3
    from tether.sim.demos import attempt_seed
    from tether.sim.expert import ScriptedExpert
    from tether.sim.layout import sample_layout
    from tether.sim.world import SimWorld
    from tether.summary import toggle_waypoints
    from tether.warping import warp_trajectory
    from tether.world import Recording

    task = "pineapple-table-bowl"
    work = Path(tempfile.mkdtemp(prefix="robot_kit_franky_"))
    make_cell(work)
    plans, info = {}, {}
    rng = np.random.default_rng(seed)
    with SimWorld(render=False, cameras=[]) as w:
        attempt = 0
        while len(plans) < n_plans and attempt < 3 * n_plans:
            r = attempt_seed(seed, task, attempt)
            w.reset(sample_layout(w, r, task))
            demo = ScriptedExpert(w, r).plan(task)
            start = w.truth.snapshot()
            o = w.execute(demo, record=Recording(task, task))
            attempt += 1
            if not (o.completed and w.truth.evaluate(task, start).success):
                continue
            acts = o.episode.actions
            wp = toggle_waypoints(acts)
            shift = np.r_[rng.uniform(-0.05, 0.05, 2), 0.0]
            name = f"plan{len(plans)}"
            plans[name] = warp_trajectory(acts, wp, acts[wp, :3] + shift).actions
            info[name] = {"demo_attempt": attempt - 1, "shift_m": shift.tolist(), "steps": len(plans[name])}
    np.savez(work / "plans.npz", **plans)
    out = work / "result.json"
    driver = str(ROOT / "tests" / "franky_scenarios.py")
    scenarios = ["home", "refuse_workspace", "plans", "fault"]
    p = subprocess.run(["unshare", "-rn", sys.executable, driver, str(work), str(out), *scenarios],
                       capture_output=True, text=True, timeout=1800, stdin=subprocess.DEVNULL,
                       start_new_session=True,  # no terminal job control (it stopped a run once)
                       env={**os.environ, "PYTHONPATH": str(ROOT / "src")})
    if not out.is_file():
        raise SystemExit(f"franky-sim scenarios failed (rc {p.returncode}): {p.stderr[-3000:]}")
    res = json.loads(out.read_text())
    for name, r in res.get("plans", {}).get("plans", {}).items():
        append_trial(log, {"kind": "tracking", "seed": seed, "plan": name, **info[name], **r})
    f = res.get("fault", {})
    append_trial(log, {"kind": "fault", "seed": seed, **{k: v for k, v in f.items() if k != "error"},
                       "error": (f.get("error") or "")[-1500:]})
    w_ = res.get("refuse_workspace", {})
    append_trial(log, {"kind": "refusal", "seed": seed, "aborted": w_.get("aborted"),
                       "steps": w_.get("steps"), "moved_rad": w_.get("moved_rad"),
                       "reason": w_.get("reason")})
    return res


# --- summary -----------------------------------------------------------------------------------


def summarise(trials: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for dist in (True, False):
        rows = [r for r in trials if r["kind"] == "intrinsics" and r["distortion"] == dist]
        out[f"intrinsics{'' if dist else '_no_distortion'}"] = {
            k: t95([r[k] for r in rows]) for k in ("focal_pct", "principal_px", "rms_px")}
    for kind in ("known-board", "hand-eye"):
        rows = [r for r in trials if r["kind"] == kind]
        out[kind] = {k: t95([r[k] for r in rows]) for k in ("position_mm", "rotation_deg", "rms_px")}
        ok = sum(r["position_mm"] < 3 and r["rotation_deg"] < 0.3 for r in rows)
        out[kind]["within_3mm_0.3deg"] = f"{ok}/{len(rows)}"
    tr = [r for r in trials if r["kind"] == "tracking" and r.get("tracking")]
    ran = [r for r in tr if not r["aborted"]]
    out["tracking"] = {k: t95([r["tracking"][k] for r in ran]) for k in
                       ("mean_mm", "p95_mm", "max_mm", "final_mm", "max_deg")}
    out["tracking"]["plans_run"] = f"{len(ran)}/{len([r for r in trials if r['kind'] == 'tracking'])}"
    out["tracking"]["refused_or_aborted"] = [r.get("reason") for r in trials if r["kind"] == "tracking"
                                             and r["aborted"]]
    faults = [r for r in trials if r["kind"] == "fault" and r.get("ok")]
    out["fault"] = {
        "runs": len(faults),
        "ticks_after_trip": [r["steps"] - r["trip_at"] for r in faults],
        "drift_after_rad": [r["drift_after_rad"] for r in faults],
        "episode_whole": [r["reread_len"] == r["episode_len"] == r["steps"] + 1 for r in faults],
        "recovered": [not r["home_after"]["aborted"] and not r["after_recovery"]["aborted"] for r in faults],
    }
    refusals = [r for r in trials if r["kind"] == "refusal"]
    still = [bool(r["aborted"] and r["steps"] == 0 and (r["moved_rad"] or 0) < 1e-3) for r in refusals]
    out["workspace_refusal"] = {"runs": len(refusals), "refused_with_no_motion": still}
    return out


def table(s: dict[str, Any]) -> Table:
    t = Table(title="robot kit vs its stand-ins (mean ± 95 % CI over trials; max)")
    for col in ("what", "measure", "value", "target"):
        t.add_column(col)

    def cell(d: dict[str, float], unit: str, digits: int = 3) -> str:
        m, h, top = d["mean"], d["ci95"], d["max"]
        return f"{m:.{digits}f} ± {h:.{digits}f} {unit} (max {top:.{digits}f}, n={d['n']})"

    for key, label in (("intrinsics", "intrinsics (k1..k3, p1, p2 too)"),
                       ("intrinsics_no_distortion", "intrinsics (pinhole)")):
        t.add_row(label, "focal length error", cell(s[key]["focal_pct"], "%"), "< 0.5 %")
        t.add_row("", "principal point", cell(s[key]["principal_px"], "px", 2), "")
        t.add_row("", "reprojection RMS", cell(s[key]["rms_px"], "px"), "reported")
    for key in ("known-board", "hand-eye"):
        t.add_row(f"extrinsics, {key}", "position", cell(s[key]["position_mm"], "mm", 2), "< 3 mm")
        t.add_row("", "rotation", cell(s[key]["rotation_deg"], "deg"), "< 0.3 deg")
        t.add_row("", "reprojection RMS", cell(s[key]["rms_px"], "px"), "reported")
        t.add_row("", "trials within both", s[key]["within_3mm_0.3deg"], "all")
    tr = s["tracking"]
    if tr["mean_mm"]["n"]:
        t.add_row("FrankaWorld tracking", "plans run end to end", tr["plans_run"], "all")
        for k, label in (("mean_mm", "mean error"), ("p95_mm", "p95 error"), ("max_mm", "max error"),
                         ("final_mm", "settled error")):
            t.add_row("", label, cell(tr[k], "mm", 1), "reported")
        f = s["fault"]
        t.add_row("reflex fault stop", "ticks from reflex to stop", str(f["ticks_after_trip"]), "<= 3")
        drift = str([round(x, 4) for x in f["drift_after_rad"]])
        t.add_row("", "joint drift after stop (rad)", drift, "< 0.03")
        t.add_row("", "aborted episode re-read whole", str(f["episode_whole"]), "True")
        still = str(s["workspace_refusal"]["refused_with_no_motion"])
        t.add_row("workspace refusal", "refused, nothing moved", still, "True")
    return t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("runs/bench/robot_kit"))
    ap.add_argument("--seeds", type=int, default=5, help="calibration trials (each: both cameras)")
    ap.add_argument("--plans", type=int, default=5, help="warped demo plans through FrankaWorld")
    ap.add_argument("--seed", type=int, default=0, help="franky-sim demos and shifts")
    ap.add_argument("--skip-franka", action="store_true")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / "trials.jsonl"
    done = {(r["kind"], r["seed"]) for r in load_trials(log)}
    with Progress(console=console) as bar:
        task = bar.add_task("calibration seeds", total=args.seeds)
        for seed in range(args.seeds):
            if ("hand-eye", seed) not in done:
                for row in calibration_trial(seed):
                    append_trial(log, row)
            bar.advance(task)
    if not args.skip_franka and ("fault", args.seed) not in done:
        console.print("franky-sim: recording demos, then running the plans (robot time, paced)")
        franka_trials(args.plans, args.seed, log)
    s = summarise(load_trials(log))
    s["command"] = " ".join(["python", "benchmarks/robot_kit.py", *sys.argv[1:]])
    (args.out / "summary.json").write_text(json.dumps(s, indent=2, default=float))
    console.print(table(s))
    console.print(f"wrote {args.out / 'summary.json'} and {log}")


if __name__ == "__main__":
    main()
