"""Correspondence benchmark with ground truth: PCK, triangulated waypoint error, time per decision.

    python benchmarks/correspondence.py --demos runs/demos \
        [--out benchmarks/results/correspondence] [--backends sift,xfeat,dense,oracle] [--scenes 8]

Groups of pairs, all at 640x480 and seen by the same static camera:

* ``in-distribution``: the 10 pineapple-table-bowl demos' first frames -> new scenes of the
  same task (seeds disjoint from the demos', as ``tether eval`` draws them);
* ``apple``, ``strawberry``, ``basket``, ``cup``: the same demos -> scenes with that variant;
* ``turn N``: one scene -> the same scene with the fruit and the container turned N degrees.

Queries are the demos' waypoint keypoints (what the policy matches) and 40 seeded pixels on the
objects of each source view. Ground truth comes from the simulator (``tether.sim.correspondence_truth``,
the oracle's definition): a surface point keeps its place relative to its object, the turn about a
symmetric object's axis is dropped, and only points visible in the target count. For the variant
groups that truth is the oracle's *size-aware mapping* to another object (a point keeps its
relative place on the apple), not a physical identity; each scene is lifted from its own objects.
The turn groups are also scored against the rigid truth (the textured surface point itself).
PCK@k is the fraction of visible points matched within k pixels; the 3-D error is between
waypoints triangulated from matched and from true pixels in the two views. Time per decision is
what matching all queries (keypoints and object points) of 10 demos into both views of one scene
takes (first scene cold, then the median): an upper bound on a decision, which matches only the
keypoints (``tether eval --json`` and ``benchmarks/policy_table.py`` measure that).
``oracle`` is a sanity row (the oracle matcher itself, against the same truth). ``dinov2`` is not
run: only a tiny random model can be had here, whose numbers would mean nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from tether.correspondence.base import Matcher, View
from tether.correspondence.feature_cache import FeatureCache
from tether.correspondence.registry import make_matcher
from tether.geometry import triangulate_midpoint
from tether.rotations import quat_multiply
from tether.sim.config import load_config
from tether.sim.correspondence_truth import SceneRenderer, TruthRender, map_pixels
from tether.sim.evaluation import trial_rng
from tether.sim.truth import SceneRecord
from tether.sim.world import SimWorld
from tether.summary import load_summaries

TASK = "pineapple-table-bowl"
CAMS = ("left", "right")
THRESHOLDS = (2, 5, 10)
TURNS = (0, 15, 30, 60, 90, 180)


def _object_points(labels: np.ndarray, rng: np.random.Generator, n: int) -> np.ndarray:
    ys, xs = np.nonzero(labels >= 0)
    pick = rng.choice(len(xs), min(n, len(xs)), replace=False)
    return np.c_[xs[pick], ys[pick]].astype(float)


def _pck(err: np.ndarray) -> dict[str, float]:
    return {f"pck@{k}": float(np.mean(err <= k)) if len(err) else float("nan") for k in THRESHOLDS}


def _turned(scene: SceneRecord, degrees: float) -> SceneRecord:
    a = np.deg2rad(degrees)
    dq = np.array([np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)])
    objs = {k: {"position": v["position"], "quat": list(quat_multiply(dq, np.asarray(v["quat"])))}
            for k, v in scene.objects.items()}
    return SceneRecord(objs, scene.roles, scene.variant)


class Bench:
    def __init__(self, demos: Path, backends: list[str], scenes: int, seed: int) -> None:
        self.cfg = load_config()
        self.summaries = load_summaries(demos, TASK, limit=10)
        if not self.summaries:
            raise SystemExit(f"{demos}: no demos of {TASK}")
        self.scenes, self.seed = scenes, seed
        self.backends = backends
        self.matchers: dict[str, Matcher] = {}
        self.notes: dict[str, str] = {"dinov2": "skipped: only a tiny random model is available here"}
        self._cache_dir = tempfile.TemporaryDirectory()
        for b in backends:
            if b == "oracle":  # privileged: built per world, with that world's truth
                continue
            try:
                m = make_matcher(b)  # a name may carry settings: sift:coarse_color=gray
            except Exception as exc:  # a missing extra or missing weights: say so in the table
                self.notes[b] = f"skipped: {exc}"
                continue
            attach = getattr(m, "attach_cache", None)
            if attach is not None:
                attach(FeatureCache(Path(self._cache_dir.name) / b))
            self.matchers[b] = m
        self.run = [b for b in backends if b in self.matchers or b == "oracle"]
        demo_world = SimWorld(self.cfg, cameras=list(CAMS))
        renderer = SceneRenderer(demo_world.truth)
        self.demo_scene = {d.episode: demo_world.truth.scene_at(d.origin("first")) for d in self.summaries}
        self.demo_truth = {(d.episode, c): renderer.render(self.demo_scene[d.episode], c)
                           for d in self.summaries for c in CAMS}
        renderer.close()
        demo_world.close()

    def _world(self, variant: str | None) -> tuple[SimWorld, dict[str, Matcher], SceneRenderer]:
        world = SimWorld(self.cfg, variant=variant, cameras=list(CAMS), noise_seed=self.seed)
        ms = {b: self.matchers[b] if b != "oracle" else make_matcher("oracle", truth=world.truth)
              for b in self.run}
        return world, ms, SceneRenderer(world.truth)

    def demo_group(self, variant: str | None) -> dict[str, Any]:
        """Every demo -> ``scenes`` new scenes of the task (optionally with a variant)."""
        world, ms, renderer = self._world(variant)
        rows: dict[str, dict[str, list]] = {b: {"kp": [], "obj": [], "w3d": [], "t": []} for b in ms}
        for s in range(self.scenes):
            world.truth.reset_scene(trial_rng(self.seed, s), TASK)
            world.relight()  # the light drifts from one episode to the next
            obs = world.observe()
            scene = world.truth.scene_at(obs.frame_id)
            truth_t = {c: renderer.render(scene, c) for c in CAMS}
            queries = {}
            for d in self.summaries:
                rng = np.random.default_rng([self.seed, d.episode, s])
                for c in CAMS:
                    obj = _object_points(self.demo_truth[d.episode, c].labels, rng, 40)
                    px = np.r_[d.keypoints[c], obj]
                    uv, vis, _ = map_pixels(self.demo_truth[d.episode, c], truth_t[c], px)
                    queries[d.episode, c] = (px, uv, vis, len(d.keypoints[c]))
            for b, m in ms.items():
                t0 = time.perf_counter()
                got = {}
                for d in self.summaries:
                    for c in CAMS:
                        src = View(d.images[c], c, d.calibration[c], d.origin("first"), persistent=True)
                        got[d.episode, c] = m.match(src, queries[d.episode, c][0], View.of(obs, c)).pixels
                rows[b]["t"].append(time.perf_counter() - t0)
                for d in self.summaries:
                    for c in CAMS:
                        px, uv, vis, nk = queries[d.episode, c]
                        err = np.linalg.norm(got[d.episode, c] - uv, axis=1)
                        rows[b]["kp"] += err[:nk][vis[:nk]].tolist()
                        rows[b]["obj"] += err[nk:][vis[nk:]].tolist()
                    _, ua, va, nk = queries[d.episode, "left"]
                    _, ub, vb, _ = queries[d.episode, "right"]
                    both = va[:nk] & vb[:nk]
                    if both.any():
                        cal_a, cal_b = obs.calibrations["left"], obs.calibrations["right"]
                        w_true, _ = triangulate_midpoint(cal_a, ua[:nk][both], cal_b, ub[:nk][both])
                        w_got, _ = triangulate_midpoint(cal_a, got[d.episode, "left"][:nk][both], cal_b,
                                                        got[d.episode, "right"][:nk][both])
                        gap = np.atleast_2d(w_got) - np.atleast_2d(w_true)
                        rows[b]["w3d"] += np.linalg.norm(gap, axis=1).tolist()
        renderer.close()
        world.close()
        return {b: self._summarise(r) for b, r in rows.items()}

    def turn_groups(self) -> dict[str, Any]:
        """One scene -> the same scene with both objects turned; object points only."""
        world, ms, renderer = self._world(None)
        out: dict[str, Any] = {}
        for deg in TURNS:
            rows = {b: {"obj": [], "rigid": [], "t": []} for b in ms}
            for s in range(self.scenes):
                world.truth.reset_scene(trial_rng(self.seed + 1, s), TASK)
                before = world.observe()
                sscene = world.truth.scene_at(before.frame_id)
                world.pose_objects(_turned(sscene, deg).objects)
                after = world.observe()
                tscene = world.truth.scene_at(after.frame_id)
                for c in CAMS:
                    ts: TruthRender = renderer.render(sscene, c)
                    tt = renderer.render(tscene, c)
                    px = _object_points(ts.labels, np.random.default_rng([self.seed, s, 5]), 60)
                    uv, vis, _ = map_pixels(ts, tt, px)
                    uvr, visr, _ = map_pixels(ts, tt, px, symmetric=False)
                    for b, m in ms.items():
                        t0 = time.perf_counter()
                        got = m.match(View.of(before, c), px, View.of(after, c)).pixels
                        rows[b]["t"].append(time.perf_counter() - t0)
                        rows[b]["obj"] += np.linalg.norm(got - uv, axis=1)[vis].tolist()
                        rows[b]["rigid"] += np.linalg.norm(got - uvr, axis=1)[visr].tolist()
            out[f"turn {deg}"] = {
                b: {"object_points": {**_pck(np.array(r["obj"])), "n": len(r["obj"])},
                    "object_points_rigid_truth": {**_pck(np.array(r["rigid"])), "n": len(r["rigid"])}}
                for b, r in rows.items()}
        renderer.close()
        world.close()
        return out

    @staticmethod
    def _summarise(r: dict[str, list]) -> dict[str, Any]:
        w = np.array(r["w3d"])
        t = np.array(r["t"])
        return {"keypoints": {**_pck(np.array(r["kp"])), "n": len(r["kp"])},
                "object_points": {**_pck(np.array(r["obj"])), "n": len(r["obj"])},
                "waypoint_error_mm": {"median": float(np.median(w) * 1000) if len(w) else float("nan"),
                                      "within_10mm": float(np.mean(w < 0.01)) if len(w) else float("nan"),
                                      "n": len(w)},
                "decision_s": {"first": float(t[0]) if len(t) else float("nan"),
                               "warm_median": float(np.median(t[1:])) if len(t) > 1 else float("nan")}}


def figure(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [g for g in results if not g.startswith("turn")]
    backends = list(results[groups[0]])
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2))
    width = 0.8 / len(backends)
    for i, b in enumerate(backends):
        vals = [results[g][b]["object_points"]["pck@10"] for g in groups]
        axes[0].bar(np.arange(len(groups)) + i * width, vals, width, label=b)
    axes[0].set_xticks(np.arange(len(groups)) + 0.4 - width / 2, groups)
    axes[0].set_ylabel("PCK@10 px (object points)")
    axes[0].set_ylim(0, 1)
    axes[0].legend()
    axes[0].set_title("demo -> scene (variants: size-aware truth)")
    for b in backends:
        axes[1].plot(TURNS, [results[f"turn {d}"][b]["object_points"]["pck@5"] for d in TURNS], "o-", label=b)
    axes[1].set_xlabel("turn of both objects (deg)")
    axes[1].set_ylabel("PCK@5 px (oracle truth, symmetry dropped)")
    axes[1].set_ylim(0, 1)
    axes[1].legend()
    axes[1].set_title("same objects, turned")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def table(results: dict[str, Any]) -> str:
    lines = ["| group | backend | kp PCK@2 | kp PCK@5 | kp PCK@10 | obj PCK@2 | obj PCK@5 | obj PCK@10 | "
             "waypoint err median (mm) | within 1 cm | "
             "s per scene: 10 demos x 2 views x ~44 points (first / median) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for g, per in results.items():
        for b, r in per.items():
            o = r["object_points"]
            if g.startswith("turn"):
                rr = r["object_points_rigid_truth"]
                lines.append(f"| {g} | {b} | – | – | – | {o['pck@2']:.2f} | {o['pck@5']:.2f} | "
                             f"{o['pck@10']:.2f} | rigid truth: {rr['pck@5']:.2f} @5 / "
                             f"{rr['pck@10']:.2f} @10 | | |")
                continue
            k, w, t = r["keypoints"], r["waypoint_error_mm"], r["decision_s"]
            lines.append(f"| {g} | {b} | {k['pck@2']:.2f} | {k['pck@5']:.2f} | {k['pck@10']:.2f} | "
                         f"{o['pck@2']:.2f} | {o['pck@5']:.2f} | {o['pck@10']:.2f} | {w['median']:.1f} | "
                         f"{w['within_10mm']:.2f} | {t['first']:.2f} / {t['warm_median']:.2f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/correspondence"))
    ap.add_argument("--backends", default="sift,xfeat,dense,oracle",
                    help="matchers, optionally with settings: sift:coarse_color=gray:refine_radius=2")
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--groups", default="in-distribution,apple,strawberry,basket,cup,turns")
    ap.add_argument("--combine-only", action="store_true", help="rebuild the table from the files in --out")
    args = ap.parse_args()
    if args.combine_only:
        combine(args.out)
        return
    bench = Bench(args.demos, [b for b in args.backends.split(",") if b], args.scenes, args.seed)
    results: dict[str, Any] = {}
    for g in args.groups.split(","):
        t0 = time.perf_counter()
        if g == "turns":
            results.update(bench.turn_groups())
        else:
            results[g] = bench.demo_group(None if g == "in-distribution" else g)
        print(f"{g}: {time.perf_counter() - t0:.0f} s", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    meta = {"demos": str(args.demos), "task": TASK, "scenes_per_group": args.scenes, "seed": args.seed,
            "resolution": [640, 480], "notes": bench.notes, "load_average_at_end": list(os.getloadavg()),
            "truth": "tether.sim.correspondence_truth (oracle definition; size-aware for variants)"}
    for b in bench.run:  # one file per backend, so backends can be run at different times
        per = {g: r[b] for g, r in results.items()}
        blob = json.dumps({"meta": meta, "results": per}, indent=1)
        (args.out / f"correspondence_{file_label(b)}.json").write_text(blob)
    combine(args.out)


def file_label(backend: str) -> str:
    """A backend spec as a file-name part: settings and weight paths (``dense:weights=a/b.pt``)
    keep their text with ``:`` and ``/`` turned into ``+``."""
    return backend.replace(":", "+").replace("/", "+")


def combine(out: Path) -> None:
    """Table, JSON and figure over every backend's file in ``out``."""
    results: dict[str, Any] = {}
    notes: dict[str, str] = {}
    for f in sorted(out.glob("correspondence_*.json")):
        blob = json.loads(f.read_text())
        b = f.stem.removeprefix("correspondence_")
        notes.update(blob["meta"]["notes"])
        m = blob["meta"]
        notes[f"{b} run"] = (f"{m['scenes_per_group']} scenes per group, seed {m['seed']}, "
                             f"load average at end {[round(x, 1) for x in m['load_average_at_end']]}")
        for g, r in blob["results"].items():
            results.setdefault(g, {})[b] = r
    order = ["in-distribution", "apple", "strawberry", "basket", "cup", *(f"turn {d}" for d in TURNS)]
    results = {g: results[g] for g in order if g in results}
    text = table(results)
    print(text)
    (out / "correspondence.json").write_text(json.dumps({"notes": notes, "results": results}, indent=1))
    lines = "\n".join(f"- {k}: {v}" for k, v in notes.items())
    (out / "correspondence.md").write_text(f"{text}\n\n{lines}\n")
    if any(g.startswith("turn") for g in results) and any(not g.startswith("turn") for g in results):
        figure(results, out / "correspondence.png")


if __name__ == "__main__":
    main()
