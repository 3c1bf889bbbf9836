"""Train the ``dense`` matcher in the simulated world, from procedural fruits and containers.

    python benchmarks/train_matcher.py [--out runs/matcher] [--steps 8000] [--seed 0]
        [--weights src/tether/correspondence/weights/dense.pt]

1. Renders procedural worlds (``tether.sim.matcher_data``; the evaluation variants apple,
   strawberry, basket and cup are held out) with the default scene's camera noise and light
   drift, as the matcher sees the world when it is used, skipping worlds already on disk.
2. Trains :class:`~tether.correspondence.dense_net.DenseDescriptorNet` with a pixel-level
   contrastive loss: a source pixel's descriptor must be nearer to the descriptor at its true
   target location (from the simulator, see ``tether.sim.correspondence_truth``) than to every
   target cell more than one cell away. Pairs are the same object moved and turned, or two
   instances of a category mapped by relative position on the object; most pairs
   (``--container-fraction``) centre on the container, the harder transfer (bowl -> basket, cup).
3. Writes the weights (float16) where the package loads them, and the log beside them.

Seeded and resumable: a checkpoint is written every ``--checkpoint-every`` steps and a killed run
started again with the same arguments goes on from it (the random streams are per step, so a
resumed run draws the same pairs as an unbroken one).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as nnf
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from tether.correspondence.dense import WEIGHTS_FILE, half_size
from tether.correspondence.dense_net import DenseDescriptorNet
from tether.sim.matcher_data import RenderConfig, RenderSet, render_all


def _jitter(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Mild photometric change (gain, offset, per-channel tint) and a little extra sensor noise,
    on top of the renders' own camera noise and light drift."""
    x = img.astype(np.float32) * rng.uniform(0.8, 1.2) + rng.uniform(-15, 15)
    x *= rng.uniform(0.92, 1.08, 3)[None, None, :]
    x += rng.standard_normal(x.shape).astype(np.float32) * rng.uniform(0.0, 2.0)
    return np.clip(x, 0, 255).astype(np.uint8)


def _crop_origin(labels: np.ndarray, role_label: int, size: int, rng: np.random.Generator) -> np.ndarray:
    """Top-left (x, y) of a half-size crop around an object (full-size labels)."""
    ys, xs = np.nonzero(labels == role_label)
    H, W = labels.shape[0] // 2, labels.shape[1] // 2
    if len(xs):
        c = np.array([xs.mean(), ys.mean()]) / 2.0 + rng.uniform(-size / 4, size / 4, 2)
    else:
        c = rng.uniform([size / 2, size / 2], [W - size / 2, H - size / 2])
    o = np.round(c - size / 2).astype(int)
    return np.clip(o, 0, [W - size, H - size])


def make_batch(data: RenderSet, rng: np.random.Generator, pairs: int, crop: int, queries: int,
               cross_fraction: float, container_fraction: float = 0.5
               ) -> tuple[torch.Tensor, list[tuple[np.ndarray, np.ndarray]]]:
    """Crops (2*pairs, 3, crop, crop) and per pair (source, target) query points in crop pixels.

    Each pair's crops centre on the fruit or (``container_fraction`` of pairs) the container.
    """
    imgs, pts = [], []
    while len(pts) < pairs:
        src, tgt = data.sample_pair(rng, cross_fraction)
        ts, tt = data.truth(*src), data.truth(*tgt)
        role = int(rng.random() < container_fraction)
        ls = next(i for i, f in enumerate(ts.objects) if f.role == ("fruit", "container")[role])
        lt = next(i for i, f in enumerate(tt.objects) if f.role == ("fruit", "container")[role])
        os_, ot = _crop_origin(ts.labels, ls, crop, rng), _crop_origin(tt.labels, lt, crop, rng)
        # query pixels (full size) inside the source crop: mostly on objects
        x0, y0 = os_ * 2
        win = ts.labels[y0 : y0 + 2 * crop, x0 : x0 + 2 * crop]
        ys, xs = np.nonzero(win >= 0)
        n_obj = min(len(xs), int(queries * 1.5))
        pick = rng.choice(len(xs), n_obj, replace=False) if n_obj else np.zeros(0, int)
        anywhere = rng.uniform(0, 2 * crop - 1, (queries // 2, 2))
        q = np.r_[np.c_[xs[pick], ys[pick]].astype(float) + rng.uniform(-0.5, 0.5, (n_obj, 2)), anywhere]
        q = q + [x0, y0]
        uv, vis, _ = data.correspondences(src, tgt, q)
        # to half-size crop pixels, keep what lands inside the target crop
        qs = (q + 0.5) / 2 - 0.5 - os_
        qt = (uv + 0.5) / 2 - 0.5 - ot
        ok = vis & np.all((qt >= 0) & (qt <= crop - 1), axis=1)
        if ok.sum() < 16:
            continue
        sel = np.flatnonzero(ok)[:queries]
        for (w, lay, cam), o in ((src, os_), (tgt, ot)):
            full = data.image(w, lay, cam)
            half = cv2.resize(full, half_size(full.shape), interpolation=cv2.INTER_AREA)
            imgs.append(_jitter(half[o[1] : o[1] + crop, o[0] : o[0] + crop], rng))
        pts.append((qs[sel], qt[sel]))
    x = torch.from_numpy(np.stack(imgs)).permute(0, 3, 1, 2).float()
    return x, pts


def sample_at(fmap: torch.Tensor, px: torch.Tensor, in_size: int) -> torch.Tensor:
    """Bilinear descriptors (N, C) of one (C, h, w) map at input-crop pixels (N, 2)."""
    g = (px + 0.5) / in_size * 2 - 1
    out = nnf.grid_sample(fmap[None], g.view(1, -1, 1, 2).float(), mode="bilinear", align_corners=False)
    return nnf.normalize(out[0, :, :, 0].T, dim=1)


def contrastive_loss(feats: torch.Tensor, pts: list[tuple[np.ndarray, np.ndarray]], crop: int,
                     temperature: float, exclude_cells: float) -> tuple[torch.Tensor, float]:
    """InfoNCE of each query against every target cell; cells near the truth are not negatives.

    Returns the loss and the fraction of queries whose best cell is within 1.5 cells of the truth.
    """
    losses, hits, n = [], 0, 0
    _, _, h, w = feats.shape
    stride = crop / w
    cu = (torch.arange(w) + 0.5) * stride - 0.5
    cv = (torch.arange(h) + 0.5) * stride - 0.5
    grid = torch.stack(torch.meshgrid(cv, cu, indexing="ij"), -1).view(-1, 2).flip(1)  # (h*w, 2) as (u, v)
    for i, (qs, qt) in enumerate(pts):
        fs, ft = feats[2 * i], feats[2 * i + 1]
        q = sample_at(fs, torch.from_numpy(qs), crop)
        tq = torch.from_numpy(qt).float()
        pos = (q * sample_at(ft, tq, crop)).sum(1, keepdim=True)
        allc = q @ ft.reshape(ft.shape[0], -1)  # (N, h*w)
        dist = torch.cdist(tq, grid) / stride  # in cells
        allc = allc.masked_fill(dist < exclude_cells, -1e4 * temperature)
        logits = torch.cat([pos, allc], 1) / temperature
        losses.append(nnf.cross_entropy(logits, torch.zeros(len(q), dtype=torch.long)))
        best = (q @ ft.reshape(ft.shape[0], -1)).argmax(1)
        hits += int((dist[torch.arange(len(q)), best] < 1.5).sum())
        n += len(q)
    return torch.stack(losses).mean(), hits / max(n, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("runs/matcher"))
    ap.add_argument("--weights", type=Path, default=Path("src/tether/correspondence/weights") / WEIGHTS_FILE)
    ap.add_argument("--log", type=Path, default=Path("benchmarks/results/correspondence/train_log.jsonl"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--worlds", type=int, default=280)
    ap.add_argument("--layouts", type=int, default=4)
    ap.add_argument("--steps", type=int, default=8000)
    ap.add_argument("--pairs", type=int, default=4)
    ap.add_argument("--crop", type=int, default=96, help="half-size crop side (multiple of 16)")
    ap.add_argument("--queries", type=int, default=96)
    ap.add_argument("--cross-fraction", type=float, default=0.5)
    ap.add_argument("--container-fraction", type=float, default=0.6,
                    help="pairs whose crops centre on the container (the harder transfer)")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--temperature", type=float, default=0.05)
    ap.add_argument("--checkpoint-every", type=int, default=25)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    if args.crop % 16:
        ap.error("--crop must be a multiple of 16")
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rcfg = RenderConfig(worlds=args.worlds, layouts=args.layouts, seed=args.seed)
    t_render, cpu_render = time.perf_counter(), time.process_time()
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TimeElapsedColumn(), TimeRemainingColumn()) as bar:
        t = bar.add_task("render worlds", total=rcfg.worlds)
        paths = render_all(args.out / "renders", rcfg, progress=lambda i: bar.update(t, completed=i + 1))
    render_s, render_cpu_s = time.perf_counter() - t_render, time.process_time() - cpu_render
    data = RenderSet(paths)
    net = DenseDescriptorNet()
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=args.steps, pct_start=0.05)
    ckpt = args.out / "checkpoint.pt"
    start, elapsed, cpu = 0, 0.0, 0.0
    if ckpt.exists():
        state = torch.load(ckpt, map_location="cpu", weights_only=False)
        if state["args"] == {k: v for k, v in vars(args).items() if k not in ("threads",)}:
            net.load_state_dict(state["net"])
            opt.load_state_dict(state["opt"])
            sched.load_state_dict(state["sched"])
            start, elapsed, cpu = state["step"], state["elapsed"], state.get("cpu", 0.0)
            print(f"resuming from step {start}", flush=True)
        else:
            print("checkpoint was made with other arguments: starting over", flush=True)
    args.log.parent.mkdir(parents=True, exist_ok=True)
    if start == 0:  # the renders' time (0 when they were all on disk already), then one line per checkpoint
        args.log.write_text(json.dumps({"render_worlds": args.worlds, "render_wall_s": round(render_s, 1),
                                        "render_cpu_s": round(render_cpu_s, 1),
                                        "load_average": [round(x, 1) for x in os.getloadavg()]}) + "\n")
    net.train()
    t_last, c_last = time.perf_counter(), time.process_time()
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TimeRemainingColumn()) as bar:
        t = bar.add_task("train", total=args.steps, completed=start, info="")
        run_loss, run_acc = [], []
        for step in range(start, args.steps):
            rng = np.random.default_rng([args.seed, step])
            torch.manual_seed(args.seed * 1_000_003 + step)
            x, pts = make_batch(data, rng, args.pairs, args.crop, args.queries, args.cross_fraction,
                                args.container_fraction)
            feats = net(x)
            loss, acc = contrastive_loss(feats, pts, args.crop, args.temperature, 1.0)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            run_loss.append(float(loss.detach()))
            run_acc.append(acc)
            info = f"loss {np.mean(run_loss[-50:]):.3f} acc {np.mean(run_acc[-50:]):.2f}"
            bar.update(t, completed=step + 1, info=info)
            if (step + 1) % args.checkpoint_every == 0 or step + 1 == args.steps:
                now, cnow = time.perf_counter(), time.process_time()
                elapsed += now - t_last
                cpu += cnow - c_last
                t_last, c_last = now, cnow
                with args.log.open("a") as f:
                    f.write(json.dumps({"step": step + 1, "loss": float(np.mean(run_loss)),
                                        "acc_1.5cells": float(np.mean(run_acc)),
                                        "lr": sched.get_last_lr()[0], "elapsed_s": round(elapsed, 1),
                                        "cpu_s": round(cpu, 1),
                                        "load_average": round(os.getloadavg()[0], 1)}) + "\n")
                run_loss, run_acc = [], []
                saved = {k: v for k, v in vars(args).items() if k not in ("threads",)}
                blob = {"net": net.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
                        "step": step + 1, "elapsed": elapsed, "cpu": cpu, "args": saved}
                torch.save(blob, ckpt.with_suffix(".tmp"))
                ckpt.with_suffix(".tmp").replace(ckpt)
    args.weights.parent.mkdir(parents=True, exist_ok=True)
    meta = {"dim": net.dim, "widths": list(net.widths), "steps": args.steps, "seed": args.seed,
            "worlds": args.worlds, "layouts": args.layouts,
            "held_out": ["apple", "strawberry", "basket", "cup"],
            "container_fraction": args.container_fraction,
            "camera_noise": "default scene (read noise, gain flicker, light drift)",
            "train_seconds": round(elapsed, 1), "train_cpu_seconds": round(cpu, 1)}
    torch.save({"state": {k: v.half() for k, v in net.state_dict().items()}, "meta": meta}, args.weights)
    print(f"wrote {args.weights} ({args.weights.stat().st_size / 1e6:.1f} MB) after {elapsed / 60:.1f} min")


if __name__ == "__main__":
    main()
