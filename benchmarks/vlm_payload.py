"""Bytes and images per VLM planner and judge call: PNG at full size (what play sent before) vs the
defaults (JPEG q85, at most 768 px, the paper's views), on frames the simulator renders.

    python benchmarks/vlm_payload.py [--scenes 5] [--out benchmarks/results/vlm_payload]

Each call goes through the real SDKs (openai, and google-genai where installed) to tether's
stand-in server on 127.0.0.1, which reports the HTTP body it received; the table gives that
body's size, the client's own count (``CallStats.bytes_sent``), the encoded image bytes, and the
Gemini image tokens of what was sent (258 per image up to 384 px a side, else 258 per 768×768
tile). Image fidelity is the PSNR of the sent JPEG against the frame at the same size. Sizes are
deterministic (rendered layouts from fixed seeds); no timings are taken.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from tether.interfaces import JudgeContext
from tether.sim.config import load_config
from tether.sim.layout import sample_layout
from tether.sim.world import SimWorld
from tether.tasks import PLAY_TASKS
from tether.vlm import images as vlm_images
from tether.vlm.backends import make_judge, make_planner
from tether.vlm.settings import JUDGE_SETTINGS, PLANNER_SETTINGS, VLMSettings
from tether.vlm.standin import StandinVLM
from tether.world import Observation, RobotState

ALL = ("left", "right", "wrist")
# name -> (planner settings, judge settings)
VARIANTS: dict[str, tuple[VLMSettings, VLMSettings]] = {
    "png-full-all-cameras (before)": (
        PLANNER_SETTINGS.with_changes(image_format="png", max_side=None, cameras=ALL),
        JUDGE_SETTINGS.with_changes(image_format="png", max_side=None, cameras=ALL)),
    "png-full-paper-views": (
        PLANNER_SETTINGS.with_changes(image_format="png", max_side=None),
        JUDGE_SETTINGS.with_changes(image_format="png", max_side=None)),
    "jpeg-q85-768 (default)": (PLANNER_SETTINGS, JUDGE_SETTINGS),
    "jpeg-q85-384": (PLANNER_SETTINGS.with_changes(max_side=384), JUDGE_SETTINGS.with_changes(max_side=384)),
    "jpeg-q95-768": (PLANNER_SETTINGS.with_changes(jpeg_quality=95),
                     JUDGE_SETTINGS.with_changes(jpeg_quality=95)),
}
TARGET = "pineapple-table-shelf"


def observation(frames: dict[str, np.ndarray], frame_id: str) -> Observation:
    robot = RobotState(np.zeros(3), np.array([1.0, 0, 0, 0]), 0.08, False, np.zeros(7))
    return Observation(frames, {}, robot, 0.0, frame_id)


def render_scenes(n: int, size: tuple[int, int] | None) -> list[dict[str, np.ndarray]]:
    """``n`` play layouts rendered by every camera; ``size`` (w, h) overrides the static cameras'."""
    cfg = load_config()
    if size is not None:
        w, h = size
        cams = {k: (replace(c, width=w, height=h) if k != "wrist" else c) for k, c in cfg.cameras.items()}
        cfg = replace(cfg, cameras=cams)
    world = SimWorld(cfg)
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        world.reset(sample_layout(world, rng))
        out.append(world.render())
    world.close()
    return out


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(255.0**2 / mse)


def fidelity(frames: dict[str, np.ndarray], settings: VLMSettings) -> float | None:
    """Mean PSNR of the sent views against the frames at the sent size; ``None`` when lossless."""
    values = []
    for cam in settings.cameras or ALL:
        small = vlm_images.downscale(frames[cam], settings.max_side)
        (enc,) = vlm_images.prepare([("x", frames[cam])], settings)
        values.append(psnr(vlm_images.decode(enc.data), small))
    mean = float(np.mean(values))
    return None if mean == float("inf") else round(mean, 2)


def measure(api: str, scenes: list[dict[str, np.ndarray]], planner_s: VLMSettings,
            judge_s: VLMSettings) -> dict[str, Any]:
    with StandinVLM() as server:
        kw = ({"model": "standin", "base_url": server.openai_base_url} if api == "openai"
              else {"api_key": "not-a-key", "base_url": server.gemini_base_url})
        planner = make_planner(api, settings=planner_s, **kw)
        judge = make_judge(api, settings=judge_s, **kw)
        rows: dict[str, list[dict[str, Any]]] = {"planner": [], "judge": []}
        for i, frames in enumerate(scenes):
            before = observation(frames, f"s{i}")
            after = observation(scenes[(i + 1) % len(scenes)], f"s{i + 1}")
            reply = planner.plan(before, TARGET, list(PLAY_TASKS))
            verdict = judge.judge(before, after, JudgeContext(PLAY_TASKS[0]))
            for role, stats in (("planner", reply.stats), ("judge", verdict.stats)):
                req = server.requests[-1 if role == "judge" else -2]
                rows[role].append({
                    "images": stats.images, "image_bytes": stats.image_bytes, "bytes_sent": stats.bytes_sent,
                    "http_body_bytes": req.body_bytes,
                    "gemini_image_tokens": sum(vlm_images.gemini_image_tokens(*wh) for wh in req.image_sizes),
                    "sizes": [list(s) for s in req.image_sizes]})
    out: dict[str, Any] = {}
    for role, rs in rows.items():
        out[role] = {k: float(np.mean([r[k] for r in rs])) for k in
                     ("images", "image_bytes", "bytes_sent", "http_body_bytes", "gemini_image_tokens")}
        out[role]["http_body_bytes_min"] = min(r["http_body_bytes"] for r in rs)
        out[role]["http_body_bytes_max"] = max(r["http_body_bytes"] for r in rs)
        out[role]["sizes"] = rs[0]["sizes"]
    return out


def table(label: str, n: int, per_variant: dict[str, Any], apis: list[str]) -> list[str]:
    gem = "gemini" in apis
    lines = [f"## {label} ({n} rendered layouts; means; HTTP body as the stand-in received it)", "",
             "| variant | role | images | sizes sent | image KB | HTTP body KB (openai) | "
             + ("HTTP body KB (gemini) | " if gem else "") + "Gemini image tokens | PSNR dB (static views) |",
             "|---|---|---|---|---|---|" + ("---|" if gem else "") + "---|---|"]
    for name, v in per_variant.items():
        for role in ("planner", "judge"):
            o = v["openai"][role]
            sizes = ", ".join(f"{w}x{h}" for w, h in sorted({tuple(s) for s in o["sizes"]}, reverse=True))
            g = f"{v['gemini'][role]['http_body_bytes'] / 1000:.0f} | " if gem else ""
            ps = v["psnr_db"]["planner"]
            lines.append(f"| {name} | {role} | {o['images']:.0f} | {sizes} | {o['image_bytes'] / 1000:.0f} | "
                         f"{o['http_body_bytes'] / 1000:.0f} | {g}{o['gemini_image_tokens']:.0f} | "
                         f"{'lossless' if ps is None else f'{ps:.1f}'} |")
    return [*lines, ""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/vlm_payload"))
    args = ap.parse_args()
    apis = ["openai"] + (["gemini"] if importlib.util.find_spec("google.genai") else [])
    results: dict[str, Any] = {"scenes": args.scenes, "target": TARGET, "apis": apis, "cameras": {}}
    lines: list[str] = []
    for label, size in (("sim 640x480 static, 320x240 wrist", None),
                        ("static cameras at 1280x720 (a real cell's HD720), wrist 320x240", (1280, 720))):
        scenes = render_scenes(args.scenes, size)
        per_variant = {}
        for name, (ps, js) in VARIANTS.items():
            per_variant[name] = {"planner_settings": asdict(ps), "judge_settings": asdict(js),
                                 "psnr_db": {"planner": fidelity(scenes[0], ps)},
                                 **{api: measure(api, scenes, ps, js) for api in apis}}
        results["cameras"][label] = per_variant
        lines += table(label, args.scenes, per_variant, apis)
    print("\n" + "\n".join(lines))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "vlm_payload.json"
    path.write_text(json.dumps(results, indent=2, allow_nan=False))
    (args.out / "vlm_payload.md").write_text("\n".join(lines))
    print(f"wrote {path} and vlm_payload.md")


if __name__ == "__main__":
    main()
