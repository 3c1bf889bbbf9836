"""The ``tether`` command: a thin layer over the library."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from tether import cli_robot as robot_cli
from tether.correspondence.registry import default_matcher
from tether.errors import TetherError
from tether.learn.config import TrainConfig
from tether.play.config import defaults as play_defaults

app = typer.Typer(no_args_is_help=True, help="tether: few-demo trajectory warping and play.")
sim_app = typer.Typer(no_args_is_help=True, help="The simulated play world.")
demos_app = typer.Typer(no_args_is_help=True, help="Scripted demonstrations and datasets.")
app.add_typer(sim_app, name="sim")
app.add_typer(demos_app, name="demos")
play_app = typer.Typer(help="Autonomous functional play.", invoke_without_command=True)
app.add_typer(play_app, name="play")
app.add_typer(__import__("tether.learn.cli", fromlist=["app"]).app, name="learn")
app.add_typer(robot_cli.robot_app, name="robot")
app.add_typer(robot_cli.calibrate_app, name="calibrate")
demos_app.command("teleop")(robot_cli.demos_teleop)
console = Console(stderr=True)

ConfigOpt = Annotated[Path | None, typer.Option("--config", help="Scene config (TOML).")]
VariantOpt = Annotated[str | None, typer.Option("--variant", help="apple, strawberry, basket, cup")]
CorrespondenceOpt = Annotated[str, typer.Option("--correspondence", help="Matcher: dense, sift, xfeat, "
                                                "dinov2, oracle (simulated worlds), with settings as "
                                                "NAME:KEY=VALUE.")]
DEFAULT_MATCHER = default_matcher()  # dense where torch is installed, else sift


def _bar(status: bool = False) -> Progress:
    """A progress bar on stderr; with a ``status`` column when asked."""
    cols = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn()]
    if status:
        cols.append(TextColumn("{task.fields[status]}"))
    return Progress(*cols, TimeElapsedColumn(), console=console)


def _say(text: object, style: str | None = None) -> None:
    """Print text that may come from outside (VLM replies, paths, error messages) verbatim:
    never parsed as Rich markup, so ``[/INST]`` or ``[bold]`` in it is shown as it is."""
    console.print(str(text), markup=False, highlight=False, style=style)


def _fail(exc: Exception) -> None:
    console.print("[bold red]error:[/] ", end="")
    _say(exc)
    raise typer.Exit(code=2)


DistractorOpt = Annotated[int | None, typer.Option("--distractors", help="Extra objects on the table.")]
WorkersOpt = Annotated[int, typer.Option("--workers", min=1, help="Worlds at once, on Ray workers (1: in "
                                         "this process, no Ray).")]
AddressOpt = Annotated[str | None, typer.Option("--address", help="Ray cluster to run the workers on: "
                                                "'auto' or ray://HOST:10001 (default: a local Ray).")]


def _load(config: Path | None, distractors: int | None = None):
    from dataclasses import replace

    from tether.sim.config import load_config

    cfg = load_config(config)
    return cfg if distractors is None else replace(cfg, distractors=distractors)


@sim_app.command("snapshot")
def sim_snapshot(
    out: Annotated[Path, typer.Option("--out", help="Output directory.")],
    config: ConfigOpt = None,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    variant: VariantOpt = None,
    task: Annotated[str | None, typer.Option("--task", help="Lay out for this task.")] = None,
    distractors: DistractorOpt = None,
) -> None:
    """Render every camera of a randomised scene and save its calibration."""
    try:
        import numpy as np

        from tether.sim.challenge.config import scene_for
        from tether.sim.world import SimWorld
        from tether.viz import image_grid, save_image

        with SimWorld(scene_for(task, _load(config, distractors)), variant=variant) as world:
            world.truth.reset_scene(np.random.default_rng(seed), task)
            images = world.render()
            out.mkdir(parents=True, exist_ok=True)
            for cam, img in images.items():
                save_image(out / f"{cam}.png", img)
            save_image(out / "views.png", image_grid(images))
            calib = {c: k.to_dict() for c, k in world.calibrations().items()}
            calib["_note"] = "OpenCV convention; wrist pose is the pose at snapshot time"
            (out / "calibration.json").write_text(json.dumps(calib, indent=2))
        _say(f"wrote {', '.join(f'{c}.png' for c in images)} and calibration.json to {out}")
    except TetherError as exc:
        _fail(exc)


@demos_app.command("record")
def demos_record(
    task: Annotated[str, typer.Option("--task")],
    num: Annotated[int, typer.Option("--num", help="Successful demos wanted.")],
    out: Annotated[Path, typer.Option("--out", help="Dataset directory (created or appended).")],
    seed: Annotated[int, typer.Option("--seed")] = 0,
    config: ConfigOpt = None,
    variant: VariantOpt = None,
    keep_failures: Annotated[bool, typer.Option("--keep-failures")] = False,
    distractors: DistractorOpt = None,
    workers: WorkersOpt = 1,
    address: AddressOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON summary last.")] = False,
) -> None:
    """Record scripted demonstrations of TASK into a LeRobot v3 dataset."""
    try:
        from tether.sim.demos import record_demos
        from tether.sim.workers import sim_workers

        pool = sim_workers(workers, address)
        try:
            with _bar(True) as bar:
                tid = bar.add_task(task, total=num, status="")

                def on_attempt(attempts: int, successes: int, ok: bool) -> None:
                    bar.update(tid, completed=successes, status=f"{attempts} attempts")

                res = record_demos(task, num, seed, out, config=_load(config, distractors), variant=variant,
                                   keep_failures=keep_failures, progress=on_attempt, workers=pool)
        finally:
            if pool is not None:
                pool.close()
        _say(f"{res.successes}/{res.attempts} attempts succeeded; dataset {out}")
        if as_json:
            print(json.dumps(res.to_dict()))
    except TetherError as exc:
        _fail(exc)


@demos_app.command("show")
def demos_show(root: Annotated[Path, typer.Argument(help="Dataset directory.")]) -> None:
    """Summarise a dataset: episodes per task, successes, frames, cameras."""
    try:
        from tether.data import EpisodeDataset

        ds = EpisodeDataset.open(root)
        meta = ds.episodes_meta()
        table = Table(title=escape(f"{root}  ({len(ds)} episodes, {ds.total_frames} frames, {ds.fps} Hz)"))
        for col in ("task", "episodes", "successes", "mean length (s)"):
            table.add_column(col)
        for t in ds.tasks:
            rows = [m for m in meta if m["task"] == t]
            if not rows:
                continue
            mean_len = sum(m["length"] for m in rows) / len(rows) / ds.fps
            table.add_row(t, str(len(rows)), str(sum(bool(m["success"]) for m in rows)),
                          f"{mean_len:.1f}")
        Console().print(table)
        cams = ", ".join(f"{c} {w}x{h}" for c, (h, w) in ds.cameras.items())
        Console().print(f"cameras: {cams}", markup=False)
    except TetherError as exc:
        _fail(exc)


@demos_app.command("view")
def demos_view(
    root: Annotated[Path, typer.Argument(help="Dataset directory.")],
    episode: Annotated[int, typer.Option("--episode")] = 0,
    out: Annotated[Path, typer.Option("--out", help=".png contact sheet or .mp4 video")] = Path(
        "episode.png"
    ),
) -> None:
    """Write a contact sheet (PNG) or a video (MP4) of one episode."""
    try:
        from tether.data import EpisodeDataset
        from tether.viz import contact_sheet, save_image, save_video

        ds = EpisodeDataset.open(root)
        if not 0 <= episode < len(ds):
            raise TetherError(f"episode {episode} out of range: the dataset has {len(ds)}")
        ep = ds.read(episode)
        if out.suffix.lower() == ".mp4":
            save_video(out, ep)
        elif out.suffix.lower() == ".png":
            save_image(out, contact_sheet(ep))
        else:
            raise TetherError(f"--out must end in .png or .mp4, got {out.name}")
        _say(f"wrote {out}")
    except TetherError as exc:
        _fail(exc)


@demos_app.command("trajectories")
def demos_trajectories(
    root: Annotated[Path, typer.Argument(help="Dataset directory.")],
    out: Annotated[Path, typer.Option("--out", help="Trajectory file to write (.npz).")],
    task: Annotated[list[str] | None, typer.Option("--task", help="Only this task (repeatable).")] = None,
    successes_only: Annotated[bool, typer.Option("--successes-only")] = False,
) -> None:
    """Save a dataset's episodes without their frames (actions, states, labels, metadata): a file
    small enough to commit, from which `tether sim rerender` rebuilds a simulated dataset."""
    try:
        from tether.data.trajectories import dataset_trajectories, save_trajectories

        items = dataset_trajectories(root, task, successes_only)
        save_trajectories(items, out)
        _say(f"wrote {len(items)} episodes ({sum(len(t.episode) for t in items)} rows) to {out} "
             f"({out.stat().st_size / 1e6:.1f} MB)")
    except TetherError as exc:
        _fail(exc)


@sim_app.command("rerender")
def sim_rerender(
    source: Annotated[Path, typer.Argument(help="Dataset directory or trajectory file (.npz).")],
    out: Annotated[Path, typer.Option("--out", help="Dataset to write (created, or resumed).")],
    task: Annotated[list[str] | None, typer.Option("--task", help="Only this task (repeatable).")] = None,
    config: ConfigOpt = None,
    seed: Annotated[int, typer.Option("--seed", help="Camera noise seed.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON summary last.")] = False,
) -> None:
    """Execute recorded simulated episodes again from their recorded starts and record fresh frames
    (privileged: reads the simulator's record of each start). Episodes whose replay leaves the
    record are left out and counted."""
    try:
        from tether.data.trajectories import dataset_trajectories, load_trajectories
        from tether.sim.demos import open_or_create
        from tether.sim.rerender import pending, rerender
        from tether.sim.world import SimWorld

        items = load_trajectories(source) if source.is_file() else dataset_trajectories(source)
        items = [t for t in items if not task or t.episode.task in task]
        if not items:
            raise TetherError(f"{source} has no episodes{' of ' + ', '.join(task) if task else ''}")
        variants = {t.episode.metadata.get("variant") for t in items}
        if len(variants) > 1:
            raise TetherError(f"{source} mixes variants {sorted(map(str, variants))}: rerender one at a time")
        variant = variants.pop()
        with SimWorld(_load(config), variant=None if variant in (None, "default") else variant,
                      noise_seed=seed) as world:
            ds = open_or_create(out, world)
            with _bar(True) as bar:
                tid = bar.add_task("rerender", total=len(pending(items, ds)), status="")
                kept = [0]

                def on_episode(_t, r) -> None:
                    kept[0] += r.kept
                    bar.update(tid, advance=1, status=f"{kept[0]} kept")

                rows = rerender(world, items, ds, on_episode)
        dropped = [r for r in rows if not r["kept"]]
        errs = [float(r["tcp_error_m"]) for r in rows if r["kept"]]
        summary = {"source": str(source), "out": str(out), "episodes": len(rows),
                   "kept": len(rows) - len(dropped), "dropped": [r["reason"] for r in dropped],
                   "max_tcp_error_m": max(errs, default=None), "privileged": True}
        _say(f"{summary['kept']}/{len(rows)} episodes re-rendered into {out}"
             + (f"; left out: {', '.join(map(str, summary['dropped']))}" if dropped else ""))
        if as_json:
            print(json.dumps(summary))
    except TetherError as exc:
        _fail(exc)


@app.command("eval")
def eval_cmd(
    task: Annotated[str, typer.Option("--task")],
    demos: Annotated[Path, typer.Option("--demos", help="Dataset with demos of the task.")],
    trials: Annotated[int, typer.Option("--trials")] = 20,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    policy: Annotated[str, typer.Option("--policy", help="tether, replay or pose-oracle")] = "tether",
    correspondence: CorrespondenceOpt = DEFAULT_MATCHER,
    num_demos: Annotated[int, typer.Option("--num-demos")] = 10,
    variant: VariantOpt = None,
    config: ConfigOpt = None,
    cross_view: Annotated[str | None, typer.Option("--cross-view", help="Matcher for the cross-view "
                                                   "safety check (off by default).")] = None,
    workers: WorkersOpt = 1,
    address: AddressOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON summary last.")] = False,
) -> None:
    """Evaluate a policy over seeded trials; success from the simulator's predicates."""
    try:
        from tether.sim.evaluation import evaluate_policy
        from tether.sim.workers import sim_workers

        pool = sim_workers(workers, address)
        try:
            with _bar(True) as bar:
                tid = bar.add_task(f"{policy} {task}", total=trials, status="")
                wins = [0]

                def on_trial(r) -> None:
                    wins[0] += int(r.success)
                    bar.update(tid, advance=1, status=f"{wins[0]} successes")

                res = evaluate_policy(task, demos, trials=trials, seed=seed, policy=policy,
                                      correspondence=correspondence, num_demos=num_demos, variant=variant,
                                      config=_load(config), progress=on_trial, cross_view=cross_view,
                                      workers=pool)
        finally:
            if pool is not None:
                pool.close()
        s = res.summary()
        _say(f"{s['successes']}/{s['trials']} successes ({s['success_rate']:.0%}), "
                      f"{s['infeasible']} infeasible, {s['mean_decision_s']:.2f} s per decision")
        if as_json:
            print(json.dumps(s))
    except TetherError as exc:
        _fail(exc)


@app.command("run")
def run_cmd(
    task: Annotated[str, typer.Option("--task")],
    demos: Annotated[Path, typer.Option("--demos")],
    out: Annotated[Path, typer.Option("--out")],
    seed: Annotated[int, typer.Option("--seed")] = 0,
    correspondence: CorrespondenceOpt = DEFAULT_MATCHER,
    variant: VariantOpt = None,
    config: ConfigOpt = None,
    trial: Annotated[int, typer.Option("--trial", help="The trial of `tether eval --seed` to show.")] = 0,
    num_demos: Annotated[int, typer.Option("--num-demos")] = 10,
    cross_view: Annotated[str | None, typer.Option("--cross-view")] = None,
) -> None:
    """One warped rollout with its pictures (correspondences, 3-D paths, rollout sheet and video)."""
    try:
        from tether.sim.evaluation import run_with_pictures

        rep = run_with_pictures(task, demos, out, seed=seed, correspondence=correspondence,
                                variant=variant, config=_load(config), trial=trial,
                                num_demos=num_demos, cross_view=cross_view)
        (out / "report.json").write_text(json.dumps(rep, indent=2, default=float))
        status = "success" if rep.get("success") else f"failure ({rep.get('reason')})"
        _say(f"{task}: {status}; pictures in {out}")
    except TetherError as exc:
        _fail(exc)


_PLAY = play_defaults()
VLM_BACKENDS = ("gemini", "openai")


def _options(items: list[str] | None) -> dict[str, object]:
    """``KEY=VALUE`` pairs; a VALUE that parses as JSON (numbers, true, null) is taken as that."""
    out: dict[str, object] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise TetherError(f"option {item!r}: expected KEY=VALUE")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


@play_app.callback()
def play_cmd(
    ctx: typer.Context,
    out: Annotated[Path | None, typer.Option("--out", help="Play directory (resumed if it exists).")] = None,
    attempts: Annotated[int, typer.Option("--attempts")] = _PLAY.attempts,
    seed: Annotated[int, typer.Option("--seed")] = _PLAY.seed,
    planner: Annotated[str, typer.Option("--planner", help="vision (the scene seen by both cameras), "
                                         "gemini or openai (VLMs), symbolic (privileged, sim only)")]
    = _PLAY.planner,
    fallback_planner: Annotated[str | None, typer.Option(
        "--fallback-planner", help="Plans when the planner fails ('none': skip the attempt).")]
    = _PLAY.fallback_planner,
    evaluator: Annotated[str, typer.Option("--evaluator", help="The judge: vision, correspondence, gemini "
                                           "or openai (VLMs), sim (privileged, sim only)")] = _PLAY.evaluator,
    detector: Annotated[str, typer.Option("--detector", help="Intervention detector: vision, none (a person "
                                          "watches), sim (privileged, sim only)")] = _PLAY.detector,
    correspondence: CorrespondenceOpt = _PLAY.correspondence,
    demos: Annotated[Path | None, typer.Option("--demos", help="Demos of every task.")] = None,
    demos_per_task: Annotated[int, typer.Option("--demos-per-task")] = _PLAY.demos_per_task,
    top_k: Annotated[int, typer.Option("--top-k")] = _PLAY.top_k,
    library: Annotated[Path | None, typer.Option("--library", help="Task library (TOML).")] = None,
    grow: Annotated[bool, typer.Option(
        "--grow/--no-grow", help="Let play successes join the demo library.")] = _PLAY.add_successes,
    spread: Annotated[bool, typer.Option(
        "--spread-dropoffs/--demo-dropoffs", help="Set objects down on the table at spots spread over the "
        "cell's zone for each (near the warped demo's own spot, clear of the other objects), or at each "
        "warped demo's own spot.")
    ] = _PLAY.spread_dropoffs,
    allow_changed: Annotated[bool, typer.Option(
        "--allow-changed", help="Resume even though settings differ from the run's saved ones.")] = False,
    planner_option: Annotated[list[str] | None, typer.Option(
        "--planner-option", help="KEY=VALUE for the planner, e.g. model=..., base_url=... (repeatable).")]
    = None,
    evaluator_option: Annotated[list[str] | None, typer.Option(
        "--evaluator-option", help="KEY=VALUE for the judge (repeatable).")] = None,
    vlm_timeout: Annotated[float | None, typer.Option(
        "--vlm-timeout", help="VLM planner/judge: seconds one request may take.")] = None,
    vlm_budget: Annotated[float | None, typer.Option(
        "--vlm-budget", help="VLM planner/judge: seconds one plan or verdict may take, retries included.")]
    = None,
    vlm_attempts: Annotated[int | None, typer.Option(
        "--vlm-attempts", help="VLM planner/judge: requests per call at most.")] = None,
    vlm_max_side: Annotated[int | None, typer.Option(
        "--vlm-max-side", help="VLM planner/judge: longest image side sent (pixels).")] = None,
    vlm_format: Annotated[str | None, typer.Option(
        "--vlm-format", help="VLM planner/judge: image encoding, jpeg or png.")] = None,
    train_every: Annotated[int | None, typer.Option(
        "--train-every", help="Every N attempts retrain a Diffusion Policy per task on the successes so "
        "far, in the background (curve in the report).")] = None,
    train_steps: Annotated[int, typer.Option("--train-steps", help="Optimiser steps per retraining "
                                             "(~75 CPU-min per task on one core at the default).")
                           ] = TrainConfig().steps,
    world: Annotated[str, typer.Option("--world", help="sim or franka (a real cell; --config is then "
                                       "its cell file)")] = "sim",
    config: robot_cli.WorldConfigOpt = None,
    workers: WorkersOpt = 1,
    address: AddressOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON summary last.")] = False,
) -> None:
    """Run autonomous play for ATTEMPTS attempts in total (a rerun with the same --out resumes,
    with any number of --workers in sim)."""
    if ctx.invoked_subcommand is not None:
        return
    if out is None:
        console.print("[bold red]error:[/] --out is required")
        raise typer.Exit(code=2)
    try:
        from rich.live import Live

        from tether.play.config import PlayConfig
        from tether.play.loop import PlayLoop
        from tether.play.report import write_report
        from tether.sim.play import sim_play_loop

        if world not in robot_cli.WORLDS:
            raise TetherError(f"--world must be one of {', '.join(robot_cli.WORLDS)}, got {world!r}")
        vlm = {k: v for k, v in (("timeout_s", vlm_timeout), ("budget_s", vlm_budget),
                                 ("max_attempts", vlm_attempts), ("max_side", vlm_max_side),
                                 ("image_format", vlm_format)) if v is not None}
        cfg = PlayConfig(out=out, attempts=attempts, seed=seed, planner=planner,
                         fallback_planner=None if fallback_planner in (None, "none") else fallback_planner,
                         evaluator=evaluator, detector=detector, correspondence=correspondence, demos=demos,
                         demos_per_task=demos_per_task, top_k=top_k, add_successes=grow, library=library,
                         spread_dropoffs=spread, planner_options={**(vlm if planner in VLM_BACKENDS else {}),
                                          **_options(planner_option)},
                         evaluator_options={**(vlm if evaluator in VLM_BACKENDS else {}),
                                            **_options(evaluator_option)})

        def table(stats) -> Table:
            s = stats.summary()
            t = Table(title=escape(f"play {out}: {s['attempts']}/{attempts} attempts"))
            for col in ("attempts", "judged successes", "rate", "interventions", "attempts/h"):
                t.add_column(col)
            t.add_row(str(s["attempts"]), str(s["successes"]), f"{s['success_rate']:.0%}",
                      str(s["interventions"]), f"{s['attempts_per_hour']:.0f}")
            for task, v in s["per_task"].items():
                t.add_row(f"  {task}", str(v["successes"]), f"of {v['attempts']}", "", "")
            return t

        shown: dict[str, Live] = {}
        if world == "sim":
            loop = sim_play_loop(cfg, _load(config), allow_changed=allow_changed,
                                 log=lambda m: _say(m, "dim"), workers=workers, address=address)
        else:
            loop = robot_cli.franka_play(cfg, config, workers=workers, address=address,
                                         allow_changed=allow_changed, log=lambda m: _say(m, "dim"),
                                         live=lambda: shown.get("live"))
        trainer = None
        if train_every:
            from tether.learn.schedule import BackgroundTrainer, TrainEvery

            trainer = BackgroundTrainer(out, out / "play", TrainEvery(train_every, train_steps))
            for folder in trainer.resume():
                _say(f"retraining again (it was cut off): {folder}", "dim")

        def on_attempt(_rec, stats) -> None:
            live.update(table(stats))
            if trainer is not None:
                trainer.on_attempt(stats.attempts, loop.success_counts)

        with Live(table(loop.stats), console=console, refresh_per_second=2) as live:
            shown["live"] = live
            loop.on_attempt = on_attempt
            try:
                stats = loop.run()
            finally:
                loop.close()
                if isinstance(loop, PlayLoop):
                    loop.world.close()
        write_report(out)
        _say(f"report: {out / 'report' / 'report.md'}")
        if as_json:
            s = stats.summary()
            keys = ("attempts", "successes", "success_rate", "true_successes", "unjudged", "interventions",
                    "interventions_truth", "attempts_per_hour", "per_task", "infeasible", "planner_failures",
                    "evaluator_failures", "planner_retries", "evaluator_retries",
                    "planner_failures_by_reason", "evaluator_failures_by_reason")
            print(json.dumps({**{k: s[k] for k in keys}, **loop.components, "workers": workers,
                              "correspondence": cfg.correspondence,
                              "privileged": s["privileged_attempts"] > 0}))
    except TetherError as exc:
        _fail(exc)


@play_app.command("report")
def play_report(out: Annotated[Path, typer.Argument(help="Play directory.")]) -> None:
    """Write the play report (markdown, PNG, JSON) for a play directory."""
    from tether.play.report import write_report

    try:
        rep = write_report(out)
    except (FileNotFoundError, TetherError) as exc:
        _fail(exc)
        return
    _say(f"{rep['attempts']} attempts, {rep['successes']} judged successes; report in {out / 'report'}")


@app.command("quickstart")
def quickstart(
    out: Annotated[Path, typer.Option("--out")] = Path("runs/default"),
    num: Annotated[int, typer.Option("--num", help="Demos per task.")] = 5,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    correspondence: CorrespondenceOpt = DEFAULT_MATCHER,
    config: ConfigOpt = None,
    workers: WorkersOpt = 1,
    address: AddressOpt = None,
) -> None:
    """The default job: a snapshot, demos of every task (recorded if missing), and one warped
    rollout per task with its pictures and a success summary."""
    try:
        from tether.sim.workers import sim_workers

        pool = sim_workers(workers, address)
        try:
            _quickstart(out, num, seed, correspondence, config, pool)
        finally:
            if pool is not None:
                pool.close()
    except TetherError as exc:
        _fail(exc)


def _quickstart(out: Path, num: int, seed: int, correspondence: str, config: Path | None, pool) -> None:
    from tether.data import EpisodeDataset
    from tether.sim.demos import ensure_demos, ensure_demos_of, successful_demos
    from tether.sim.evaluation import run_with_pictures
    from tether.sim.tasks import TASK_NAMES
    from tether.viz import contact_sheet, save_image

    sim_snapshot(out / "snapshot", config=config, seed=seed, variant=None, task=None, distractors=None)
    demos = out / "demos"
    with _bar() as bar:
        tid = bar.add_task("recording demos", total=num * len(TASK_NAMES))
        if pool is None:
            for task in TASK_NAMES:
                bar.advance(tid, min(successful_demos(demos, task), num))
                ensure_demos(task, num, seed, demos, config=_load(config),
                             progress=lambda _a, _s, ok: bar.advance(tid, int(ok)))
        else:  # every task's attempts at once, stored task after task as above
            bar.advance(tid, sum(min(successful_demos(demos, t), num) for t in TASK_NAMES))
            ensure_demos_of([(t, seed) for t in TASK_NAMES], num, demos, workers=pool, config=_load(config),
                            progress=lambda _j, _a, _s, ok: bar.advance(tid, int(ok)))
    ds = EpisodeDataset.open(demos)
    first = {}
    for m in ds.episodes_meta():
        first.setdefault(m["task"], m["index"])
    for task, i in first.items():
        save_image(out / "demo_sheets" / f"{task}.png", contact_sheet(ds.read(i)))
    reports: dict[str, dict] = {}
    with _bar() as bar:
        tid = bar.add_task("warped rollouts", total=len(TASK_NAMES))
        kwargs = {"seed": seed, "correspondence": correspondence, "config": _load(config)}
        if pool is None:
            for task in TASK_NAMES:
                reports[task] = run_with_pictures(task, demos, out / "rollouts" / task, **kwargs)
                bar.advance(tid)
        else:
            jobs = [(task, str(demos), kwargs) for task in TASK_NAMES]
            for j, (rep, files) in pool.rollouts(jobs):
                for name, data in files.items():
                    path = out / "rollouts" / TASK_NAMES[j] / name
                    path.parent.mkdir(parents=True, exist_ok=True)
                    path.write_bytes(data)
                reports[TASK_NAMES[j]] = rep
                bar.advance(tid)
    rows = [reports[t] for t in TASK_NAMES]
    lines = ["| task | success | source demo | reason |", "|---|---|---|---|"]
    lines += [f"| {r['task']} | {'yes' if r.get('success') else 'no'} | {r.get('source', '-')} | "
              f"{r.get('reason', '')} |" for r in rows]
    wins = sum(bool(r.get("success")) for r in rows)
    (out / "summary.md").write_text(
        f"# tether quickstart\n\n{wins}/{len(rows)} warped rollouts succeeded "
        f"({correspondence} correspondence, {num} demos per task).\n\n" + "\n".join(lines) + "\n")
    (out / "summary.json").write_text(json.dumps(rows, indent=2, default=float))
    Console().print("\n".join(lines), markup=False)
    _say(f"done: {wins}/{len(rows)} rollouts succeeded; see {out}/summary.md, "
         f"{out}/rollouts/<task>/ and {out}/demo_sheets/")


if __name__ == "__main__":
    app()
