"""The robot kit's commands, mounted by ``tether.cli``: ``tether robot ...``, ``tether calibrate ...``
and ``tether demos teleop``.

This is wiring, like ``tether.cli``: it picks the world (``--world sim`` builds a
:class:`~tether.sim.world.SimWorld`, ``--world franka`` a :class:`~tether.robot.franka.FrankaWorld`
from a cell file) and hands it to world-neutral procedures (``tether.calibration``,
``tether.robot.teleop``). In sim the simulator also plays the person's part (moving the board,
resetting the scene) and, labelled as privileged, reports how far the result is from its truth.
Heavy libraries load inside the commands.
"""

from __future__ import annotations

import functools
import inspect
import json
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from tether.errors import TetherError

robot_app = typer.Typer(no_args_is_help=True, help="A real robot cell (Franka through franky, cameras).")
calibrate_app = typer.Typer(no_args_is_help=True, help="ChArUco camera calibration (intrinsics, extrinsics).")
console = Console(stderr=True)

WORLDS = ("sim", "franka")
CellOpt = Annotated[Path, typer.Option("--config", help="Cell file (TOML).")]
WorldOpt = Annotated[str, typer.Option("--world", help="sim or franka")]
WorldConfigOpt = Annotated[Path | None, typer.Option(
    "--config", help="The world's config: a scene TOML for sim (default scene if left out), the cell "
    "TOML for franka (required).")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print a JSON summary last.")]
CalibrationOutOpt = Annotated[Path | None, typer.Option("--out", help="Calibration file (default: the "
                                                        "cell's).")]
IntrinsicsOpt = Annotated[str, typer.Option("--intrinsics", help="file (from `tether calibrate intrinsics`) "
                                            "or factory (RealSense)")]
# the board (the sim renders the same one), one set of options and defaults for every calibrate command
BOARD_OPTIONS = (
    ("squares", Annotated[str, typer.Option("--squares", help="Columns x rows of squares.")], "6x4"),
    ("square", Annotated[float, typer.Option("--square", help="Square side (m).")], 0.07),
    ("marker", Annotated[float, typer.Option("--marker", help="Marker side (m).")], 0.052),
    ("dictionary", Annotated[str, typer.Option("--dictionary", help="ArUco dictionary.")], "DICT_4X4_50"),
)
CamerasOpt = Annotated[list[str] | None, typer.Option("--camera", help="Camera to calibrate (repeat for "
                                                      "several; default: every static camera).")]


def _fail(exc: Exception) -> None:
    console.print("[bold red]error:[/] ", end="")
    console.print(str(exc), markup=False, highlight=False)
    raise typer.Exit(code=2)


def _say(text: object, style: str | None = None) -> None:
    console.print(str(text), markup=False, highlight=False, style=style)


# --- tether robot ------------------------------------------------------------------------------


@robot_app.command("check")
def robot_check(config: CellOpt, as_json: JsonOpt = False) -> None:
    """Connect to the arm, gripper and every camera of the cell and print what was found."""
    try:
        from tether.robot.check import check_cell
        from tether.robot.config import load_cell_config

        rep = check_cell(load_cell_config(config), log=lambda m: _say(m, "dim"))
    except TetherError as exc:
        _fail(exc)
        return
    if as_json:
        print(json.dumps(rep.to_dict(), default=str))
    else:
        Console().print_json(json.dumps(rep.to_dict(), default=str))
    for p in rep.problems:
        _say(f"problem: {p}", "bold yellow")
    _say("cell ready" if rep.ok else f"{len(rep.problems)} problem(s)", "green" if rep.ok else "red")
    if not rep.ok:
        raise typer.Exit(code=1)


@robot_app.command("example-config")
def robot_example(out: Annotated[Path | None, typer.Option("--out")] = None) -> None:
    """Print (or write) an annotated example cell file."""
    from tether.robot.config import EXAMPLE_CELL

    if out is None:
        print(EXAMPLE_CELL, end="")
    else:
        out.write_text(EXAMPLE_CELL)
        _say(f"wrote {out}")


# --- worlds ------------------------------------------------------------------------------------


def _check_world(world: str, config: Path | None) -> None:
    if world not in WORLDS:
        raise TetherError(f"--world must be one of {', '.join(WORLDS)}, got {world!r}")
    if world == "franka" and config is None:
        raise TetherError("--world franka needs --config CELL.toml (see `tether robot example-config`)")


def _scene(config: Path | None, **changes: Any) -> Any:
    from tether.sim.config import load_config

    cfg = load_config(config)
    return replace(cfg, **changes) if changes else cfg


def _franka(config: Path, **kw: Any) -> Any:
    from tether.robot.config import load_cell_config
    from tether.robot.franka import make_franka_world

    return make_franka_world(load_cell_config(config), log=lambda m: _say(m, "dim"), **kw)


# --- tether calibrate --------------------------------------------------------------------------


def _spec(squares: str, square: float, marker: float, dictionary: str) -> Any:
    from tether.calibration.board import CharucoSpec

    try:
        cols, rows = (int(v) for v in squares.lower().split("x"))
    except ValueError:
        raise TetherError(f"--squares must be COLUMNSxROWS such as 6x4, got {squares!r}") from None
    return CharucoSpec((cols, rows), square, marker, dictionary)


def _board_options(command: Callable[..., None]) -> Callable[..., None]:
    """Give a calibrate command the board's options (``BOARD_OPTIONS``) where its ``spec`` parameter
    stands; the command gets them as one ``CharucoSpec``. Typer reads the options from the
    signature, so the four are defined once instead of in every command."""
    sig = inspect.signature(command, eval_str=True)
    kind = inspect.Parameter.POSITIONAL_OR_KEYWORD
    board = [inspect.Parameter(name, kind, annotation=hint, default=default)
             for name, hint, default in BOARD_OPTIONS]
    params = [q for p in sig.parameters.values() for q in (board if p.name == "spec" else [p])]

    @functools.wraps(command)
    def run(**kwargs: Any) -> None:
        try:
            spec = _spec(*(kwargs.pop(name) for name, _, _ in BOARD_OPTIONS))
        except TetherError as exc:
            _fail(exc)
            return
        command(spec=spec, **kwargs)

    run.__signature__ = sig.replace(parameters=params)  # type: ignore[attr-defined]
    run.__annotations__ = {p.name: p.annotation for p in params}
    return run


@calibrate_app.command("board")
@_board_options
def calibrate_board(
    out: Annotated[Path, typer.Option("--out", help="PNG to print at the board's size.")],
    spec: Any = None,  # the board's options: see _board_options
) -> None:
    """Write a printable ChArUco board (300 dpi)."""
    try:
        import cv2

        cv2.imwrite(str(out), spec.image(pixels_per_metre=300 / 0.0254))
        w, h = spec.size
        _say(f"wrote {out}: print it at {w * 100:.1f} x {h * 100:.1f} cm")
    except TetherError as exc:
        _fail(exc)


def _out_file(out: Path | None, world: str, config: Path | None) -> Path:
    if out is not None:
        return out
    if world == "franka":
        from tether.robot.config import load_cell_config

        cell = load_cell_config(config)  # type: ignore[arg-type]
        if cell.calibration is not None:
            return cell.calibration
        raise TetherError("the cell file names no [calibration] file: pass --out")
    raise TetherError("--out (the calibration file to write) is required with --world sim")


def _pictures(results: dict[str, Any], out: Path, step: str) -> list[str]:
    from tether.calibration.procedure import picture
    from tether.viz import save_image

    folder = out.parent / f"{out.stem}_pictures"
    paths = []
    for cam, r in results.items():
        paths.append(str(save_image(folder / f"{cam}_{step}.png", picture(r))))
    return paths


def _sim_truth_errors(world: Any, results: dict[str, Any]) -> dict[str, dict[str, float]]:
    """(sim only, privileged) how far each result is from the simulator's true camera."""
    from tether.calibration.solve import pose_error

    out = {}
    for cam, r in results.items():
        truth = world.calibration(cam)
        e: dict[str, float] = {
            "focal_pct": float(100 * np.max(np.abs(np.diag(r.K)[:2] / np.diag(truth.K)[:2] - 1))),
            "principal_px": float(np.max(np.abs(r.K[:2, 2] - truth.K[:2, 2]))),
        }
        if r.world_from_camera is not None:
            dt, dr = pose_error(r.world_from_camera, truth.world_from_camera)
            e |= {"position_mm": 1000 * dt, "rotation_deg": dr}
        out[cam] = e
    return out


def _report(results: dict[str, Any], truth: dict[str, dict[str, float]] | None, title: str) -> None:
    t = Table(title=title)
    for col in ("camera", "views used", "corners", "reprojection RMS (px)", "worst view (px)"):
        t.add_column(col)
    if truth:
        t.add_column("vs sim truth (privileged)")
    for cam, r in results.items():
        row = [cam, f"{len(r.used)}/{len(r.views)}", str(r.corners), f"{r.rms:.3f}",
               f"{max(r.per_view_rms):.3f}"]
        if truth:
            e = truth[cam]
            txt = f"focal {e['focal_pct']:.3f} %"
            if "position_mm" in e:
                txt += f", {e['position_mm']:.2f} mm, {e['rotation_deg']:.3f} deg"
            row.append(txt)
        t.add_row(*row)
    console.print(t)


def _finish(step: str, results: dict[str, Any], out: Path, world_name: str, world: Any, spec: Any,
            as_json: bool, extra: dict[str, Any] | None = None) -> None:
    from tether.calibration.files import Lens, save_calibrations

    lenses = {c: Lens(r.K, r.distortion, r.views[0].image.shape[1], r.views[0].image.shape[0])
              for c, r in results.items()}
    calibs = {c: r.calibration() for c, r in results.items() if r.world_from_camera is not None}
    pictures = _pictures(results, out, step)
    record = {"step": step, "world": world_name, "date": datetime.now(UTC).isoformat(timespec="seconds"),
              "board": spec.to_dict(), "cameras": {c: r.summary() for c, r in results.items()},
              "pictures": pictures, **(extra or {})}
    save_calibrations(out, calibs, lenses=lenses if step == "intrinsics" else None, step=record)
    truth = _sim_truth_errors(world, results) if world_name == "sim" else None
    _report(results, truth, f"{step}: wrote {out}")
    _say(f"pictures: {', '.join(pictures)}", "dim")
    if as_json:
        summary = {"step": step, "file": str(out), "pictures": pictures,
                   "cameras": {c: {"rms_px": r.rms, "views_used": len(r.used), "views": len(r.views),
                                   "corners": r.corners} for c, r in results.items()}}
        if truth is not None:
            summary["sim_truth_error"] = truth
        print(json.dumps(summary))


def _cameras(world: Any, world_name: str, scene: Any, cameras: list[str] | None) -> list[str]:
    static = scene.static_cameras if world_name == "sim" else list(world.cameras)
    names = list(cameras) if cameras else static
    bad = [c for c in names if c not in world.cameras]
    if bad:
        raise TetherError(f"unknown camera {bad[0]!r}; the world has {', '.join(world.cameras)}")
    return names


def _lenses(out: Path, world: Any, cameras: list[str], source: str) -> dict[str, Any]:
    from tether.calibration.files import load_lenses

    if source == "factory":
        factory = getattr(world, "factory_intrinsics", None)
        if factory is None:
            raise TetherError("--intrinsics factory: this world's cameras report no factory intrinsics")
        return {c: (K, np.zeros(5)) for c, K in factory().items() if c in cameras}
    if source != "file":
        raise TetherError(f"--intrinsics must be file or factory, got {source!r}")
    return {c: (lens.K, lens.distortion) for c, lens in load_lenses(out).items() if c in cameras}


def _parse_pose(text: str) -> np.ndarray:
    from tether.rotations import euler_quat, quat_to_matrix

    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 6:
        raise TetherError(f"--board-pose must be x,y,z,roll,pitch,yaw (m, deg), got {text!r}")
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(euler_quat("xyz", np.radians(v[3:])))
    T[:3, 3] = v[:3]
    return T


def _vec3(text: str, what: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        v = np.zeros(0)
    if v.shape != (3,):
        raise TetherError(f"{what} must be x,y,z (m), got {text!r}")
    return v


# Where the board lies for known-pose extrinsics in the default sim scene: four placements on the
# table, board face up (roll 180), moved and turned between them. A real cell passes its own.
SIM_BOARD_POSES = ("0.39,0.19,0.001,180,0,0", "0.45,0.25,0.001,180,0,12", "0.33,0.12,0.001,180,0,-10",
                   "0.42,0.08,0.001,180,0,20")


def _board_world(stack: ExitStack, world: str, config: Path | None, charuco: Any = None,
                 **board_kw: Any) -> tuple[Any, Any, Any]:
    """(world, scene or None, board) for a calibration step: in sim the scene gets the ``charuco``
    board (a ``tether.sim.charuco.config_of`` result) and the simulator moves it; on a cell the
    person does (``OperatorBoard``)."""
    from tether.calibration.procedure import OperatorBoard

    if world == "sim":
        from tether.sim.charuco import SimBoard
        from tether.sim.world import SimWorld

        scene = _scene(config, charuco=charuco)
        w = stack.enter_context(SimWorld(scene))
        return w, scene, SimBoard(w, **board_kw)
    w = stack.enter_context(_franka(config, undistort=False))  # type: ignore[arg-type]
    return w, None, OperatorBoard()


def _table_board(world: str, spec: Any) -> Any:
    """The sim board lying on the table (None on a cell)."""
    if world != "sim":
        return None
    from tether.sim.charuco import config_of

    return config_of(spec, mount="table")


@calibrate_app.command("intrinsics")
@_board_options
def calibrate_intrinsics_cmd(
    out: CalibrationOutOpt = None,
    world: WorldOpt = "sim",
    config: WorldConfigOpt = None,
    cameras: CamerasOpt = None,
    views: Annotated[int, typer.Option("--views", help="Board views per camera.")] = 12,
    distortion: Annotated[bool, typer.Option("--distortion/--no-distortion",
                                             help="Estimate lens distortion too.")] = True,
    seed: Annotated[int, typer.Option("--seed", help="sim: where the simulator holds the board.")] = 0,
    spec: Any = None,  # the board's options: see _board_options
    as_json: JsonOpt = False,
) -> None:
    """Each camera's K (and distortion) from views of the ChArUco board held at many tilts.

    Writes the lens into the calibration file (``_intrinsics``); an extrinsics step then makes it
    a full calibration. A picture of every view's corners and reprojections goes beside the file."""
    try:
        from tether.calibration.procedure import intrinsics

        _check_world(world, config)
        target = _out_file(out, world, config)
        with ExitStack() as stack:
            w, scene, board = _board_world(stack, world, config, _table_board(world, spec),
                                           **({"seed": seed} if world == "sim" else {}))
            results = {c: intrinsics(w, c, spec, board, views=views, distortion=distortion)
                       for c in _cameras(w, world, scene, cameras)}
            _finish("intrinsics", results, target, world, w, spec, as_json)
    except TetherError as exc:
        _fail(exc)


@calibrate_app.command("extrinsics")
@_board_options
def calibrate_extrinsics_cmd(
    out: CalibrationOutOpt = None,
    world: WorldOpt = "sim",
    config: WorldConfigOpt = None,
    cameras: CamerasOpt = None,
    board_pose: Annotated[list[str] | None, typer.Option(
        "--board-pose", help="x,y,z,roll,pitch,yaw (m, deg) of the board frame (its origin corner, z "
        "into the board) in the robot base frame; repeat for several placements.")] = None,
    intrinsics_from: IntrinsicsOpt = "file",
    spec: Any = None,  # the board's options: see _board_options
    as_json: JsonOpt = False,
) -> None:
    """Each camera's pose in the robot base frame from the board lying at known poses."""
    try:
        from tether.calibration.procedure import known_board

        _check_world(world, config)
        target = _out_file(out, world, config)
        if not board_pose and world == "franka":
            raise TetherError("--board-pose is required with --world franka (where the board lies)")
        poses = [_parse_pose(p) for p in (board_pose or SIM_BOARD_POSES)]
        with ExitStack() as stack:
            w, scene, board = _board_world(stack, world, config, _table_board(world, spec))
            names = _cameras(w, world, scene, cameras)
            results = known_board(w, names, spec, board, poses, _lenses(target, w, names, intrinsics_from))
            _finish("known-board", results, target, world, w, spec, as_json,
                    {"board_poses": [np.round(T, 6).tolist() for T in poses]})
    except TetherError as exc:
        _fail(exc)


@calibrate_app.command("hand-eye")
@_board_options
def calibrate_hand_eye_cmd(
    out: CalibrationOutOpt = None,
    world: WorldOpt = "sim",
    config: WorldConfigOpt = None,
    cameras: CamerasOpt = None,
    poses: Annotated[int, typer.Option("--poses", help="Arm poses to view the board from.")] = 12,
    center: Annotated[str, typer.Option("--center", help="x,y,z (m) the poses spread around.")] = (
        "0.45,0,0.30"),
    tilt: Annotated[float, typer.Option("--tilt", help="Largest tilt of the gripper (deg).")] = 20.0,
    seed: Annotated[int, typer.Option("--seed", help="Which poses.")] = 0,
    intrinsics_from: IntrinsicsOpt = "file",
    spec: Any = None,  # the board's options: see _board_options
    as_json: JsonOpt = False,
) -> None:
    """Each static camera's pose from the board held by the gripper, the arm moving it through
    ``--poses`` poses (eye-to-hand ``calibrateRobotWorldHandEye``, refined on the corners)."""
    try:
        from tether.calibration.procedure import hand_eye_poses, hand_eye_views, solve_hand_eye

        _check_world(world, config)
        target = _out_file(out, world, config)
        width, height = spec.size
        held = None
        if world == "sim":
            from tether.sim.charuco import config_of

            # the board on a short rod in the gripper: centred 10 cm beyond the fingertips (the hand
            # hides little of it), face up when they point down
            held = config_of(spec, mount="gripper", position=(-width / 2, -height / 2, 0.10), rpy=(0, 0, 0))
        with ExitStack() as stack:
            w, scene, board = _board_world(stack, world, config, held)
            names = _cameras(w, world, scene, cameras)
            lenses = _lenses(target, w, names, intrinsics_from)
            targets = hand_eye_poses(_vec3(center, "--center"), poses, tilt_deg=tilt, seed=seed)
            taken = hand_eye_views(w, names, spec, board, targets, log=lambda m: _say(m, "dim"))
            results = solve_hand_eye(taken, lenses)
            _finish("hand-eye", results, target, world, w, spec, as_json)
    except TetherError as exc:
        _fail(exc)


# --- tether play --world franka ----------------------------------------------------------------


def franka_play(cfg: Any, config: Path | None, *, workers: int, address: str | None, allow_changed: bool,
                log: Callable[[str], None], live: Callable[[], Any]) -> Any:
    """The play loop of ``tether play --world franka`` (``config`` is the cell file). The person is
    asked through the terminal; ``live()`` is the live table to pause meanwhile, if one is up."""
    from tether.robot.config import load_cell_config
    from tether.robot.play import franka_play_loop

    _check_world("franka", config)
    if workers > 1 or address is not None:
        raise TetherError("--workers/--address: a Franka cell is one world; play there runs in this process")

    def ask(message: str) -> str:
        shown = live()
        if shown is not None:
            shown.stop()
        try:
            console.print(message, markup=False, highlight=False, style="bold yellow")
            return input()
        finally:
            if shown is not None:
                shown.start()

    return franka_play_loop(cfg, load_cell_config(config), ask=ask,  # type: ignore[arg-type]
                            allow_changed=allow_changed, log=log)


# --- tether demos teleop -----------------------------------------------------------------------


def _live_view() -> Callable[[Any, Any], None] | None:
    import os

    if not os.environ.get("DISPLAY"):
        return None
    import cv2

    def view(obs: Any, _action: Any) -> None:
        cv2.imshow("tether teleop", np.hstack(list(obs.images.values()))[..., ::-1])
        cv2.waitKey(1)

    return view


def demos_teleop(
    out: Annotated[Path, typer.Option("--out", help="Dataset directory (created or appended).")],
    task: Annotated[str, typer.Option("--task")],
    num: Annotated[int, typer.Option("--num", help="Episodes to record.")] = 5,
    world: WorldOpt = "sim",
    config: WorldConfigOpt = None,
    device: Annotated[str, typer.Option("--device", help="keyboard or spacemouse")] = "keyboard",
    script: Annotated[Path | None, typer.Option(
        "--script", help="Replay a key script instead of a device (one line per tick: KEYS [xN]; "
        "see tether.robot.teleop.parse_script); runs as fast as the world steps.")] = None,
    cameras: Annotated[list[str] | None, typer.Option("--camera", help="sim: cameras to record "
                                                      "(repeat; default all).")] = None,
    seed: Annotated[int, typer.Option("--seed", help="sim: the scene layouts.")] = 0,
    as_json: JsonOpt = False,
) -> None:
    """Record teleoperated demos (keyboard or SpaceMouse) into a LeRobot v3 dataset, in the
    simulated world or at a Franka cell.

    Keys: w/s a/d r/f move x/y/z, i/k j/l u/o turn, space toggles the gripper; an episode starts
    at the first motion and ends with Enter (success), x (failure) or z/Backspace (discard); q
    quits. Between episodes the arm goes home and the scene is reset (by the simulator in sim, by
    you at a real cell)."""
    try:
        from tether.data import EpisodeDataset
        from tether.robot.teleop import (
            KeyboardInput,
            SpaceMouseInput,
            TeleopSession,
            parse_script,
            scripted_keys,
        )
        from tether.tasks import TaskLibrary

        _check_world(world, config)
        library = TaskLibrary.default()
        if world == "franka":  # the cell's own tasks, as `tether play --world franka` uses them
            from tether.robot.config import load_cell_config

            cell = load_cell_config(config)  # type: ignore[arg-type]
            if cell.task_library is not None:
                library = TaskLibrary.from_toml(cell.task_library)
        spec = library.get(task)
        with ExitStack() as stack:
            notes = None
            if world == "sim":
                from tether.sim.teleop import SimEpisodeNotes, reset_for
                from tether.sim.world import SimWorld

                w: Any = stack.enter_context(SimWorld(_scene(config), cameras=cameras))
                reset = reset_for(w.truth, task, seed)
                reset(-1)
                notes = SimEpisodeNotes(w.truth, task)

                def between(k: int) -> None:
                    w.go_home()
                    reset(k)
            else:
                w = stack.enter_context(_franka(config))  # type: ignore[arg-type]

                def between(k: int) -> None:
                    w.go_home()
                    _say(f"episode {k + 1} done; reset the scene, then move to start the next", "bold")

                if w.go_home().aborted:
                    raise TetherError("the arm could not go home; clear its errors (Desk) and retry")
            if script is not None:
                if not script.is_file():
                    raise TetherError(f"key script not found: {script}")
                try:
                    inp: Any = KeyboardInput(scripted_keys(parse_script(script.read_text())))
                except ValueError as exc:
                    raise TetherError(str(exc)) from exc
            elif device == "spacemouse":
                inp = SpaceMouseInput()
            elif device == "keyboard":
                inp = KeyboardInput()
            else:
                raise TetherError(f"--device must be keyboard or spacemouse, got {device!r}")
            stack.callback(inp.close)
            obs = w.observe()
            if (out / "meta" / "info.json").exists():
                ds = EpisodeDataset.open(out)
            else:
                sizes = {c: im.shape[:2] for c, im in obs.images.items()}
                ds = EpisodeDataset.create(out, round(w.control_hz), sizes)
            session = TeleopSession(w, inp, ds, task, spec.instruction, view=_live_view(), notes=notes,
                                    realtime=script is None, metadata={"world": world})
            res = session.run(num, between=between)
        _say(f"kept {len(res.kept)} ({res.successes} marked successes, {res.aborted} aborted), "
              f"discarded {res.discarded}; dataset {out}")
        if as_json:
            print(json.dumps({"kept": res.kept, "successes": res.successes, "discarded": res.discarded,
                              "aborted": res.aborted, "quit": res.quit}))
    except TetherError as exc:
        _fail(exc)
