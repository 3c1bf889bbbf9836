"""Command-line apps of the robot kit, mounted by ``tether.cli``: ``tether robot ...``,
``tether calibrate ...`` and ``tether demos teleop``. Heavy libraries load inside the commands."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from tether.errors import TetherError

robot_app = typer.Typer(no_args_is_help=True, help="A real robot cell (Franka through franky, cameras).")
console = Console(stderr=True)

CellOpt = Annotated[Path, typer.Option("--config", help="Cell file (TOML).")]


def _fail(exc: Exception) -> None:
    console.print(f"[bold red]error:[/] {exc}")
    raise typer.Exit(code=2)


@robot_app.command("check")
def robot_check(config: CellOpt, as_json: Annotated[bool, typer.Option("--json")] = False) -> None:
    """Connect to the arm, gripper and every camera of the cell and print what was found."""
    try:
        from tether.robot.check import check_cell
        from tether.robot.config import load_cell_config

        rep = check_cell(load_cell_config(config), log=lambda m: console.print(f"[dim]{m}[/]"))
    except TetherError as exc:
        _fail(exc)
        return
    if as_json:
        print(json.dumps(rep.to_dict(), default=str))
    else:
        Console().print_json(json.dumps(rep.to_dict(), default=str))
    for p in rep.problems:
        console.print(f"[bold yellow]problem:[/] {p}")
    console.print("[green]cell ready[/]" if rep.ok else f"[red]{len(rep.problems)} problem(s)[/]")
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
        console.print(f"wrote {out}")


calibrate_app = typer.Typer(no_args_is_help=True, help="ChArUco camera calibration.")


@calibrate_app.command("board")
def calibrate_board(
    out: Annotated[Path, typer.Option("--out", help="PNG to print at the board's size.")],
    squares: Annotated[str, typer.Option("--squares")] = "6x4",
    square: Annotated[float, typer.Option("--square", help="Square side (m).")] = 0.07,
    marker: Annotated[float, typer.Option("--marker", help="Marker side (m).")] = 0.052,
    dictionary: Annotated[str, typer.Option("--dictionary")] = "DICT_4X4_50",
) -> None:
    """Write a printable ChArUco board (300 dpi)."""
    try:
        import cv2

        from tether.robot.charuco import CharucoSpec

        cols, rows = (int(v) for v in squares.lower().split("x"))
        spec = CharucoSpec((cols, rows), square, marker, dictionary)
        cv2.imwrite(str(out), spec.image(pixels_per_metre=300 / 0.0254))
        w, h = spec.size
        console.print(f"wrote {out}: print it at {w * 100:.1f} x {h * 100:.1f} cm")
    except (TetherError, ValueError) as exc:
        _fail(exc)


def demos_teleop(
    out: Annotated[Path, typer.Option("--out", help="Dataset directory (created or appended).")],
    task: Annotated[str, typer.Option("--task")],
    num: Annotated[int, typer.Option("--num", help="Episodes to record.")] = 5,
    config: Annotated[
        Path | None, typer.Option("--config", help="Cell file; without it, the simulated world.")
    ] = None,
    device: Annotated[str, typer.Option("--device", help="spacemouse or keyboard")] = "keyboard",
) -> None:
    """Record teleoperated demos (SpaceMouse or keyboard) into a LeRobot v3 dataset.

    Keys: w/s a/d r/f move x/y/z, i/k j/l u/o turn, space toggles the gripper, Enter marks the
    episode a success, x a failure, z (or Backspace) discards it, q quits."""
    try:
        from tether.data import EpisodeDataset
        from tether.robot.teleop import KeyboardInput, SpaceMouseInput, TeleopSession
        from tether.tasks import TaskLibrary

        if config is not None:
            from tether.robot.config import load_cell_config
            from tether.robot.franka import make_franka_world

            world = make_franka_world(load_cell_config(config), log=console.print)
        else:
            from tether.sim.world import SimWorld

            world = SimWorld()
            if not hasattr(world, "observe"):
                raise TetherError("this SimWorld does not implement tether.world.World yet")
        spec = TaskLibrary.default().get(task)
        obs = world.observe()
        if (out / "meta" / "info.json").exists():
            ds = EpisodeDataset.open(out)
        else:
            ds = EpisodeDataset.create(
                out, round(world.control_hz), {c: im.shape[:2] for c, im in obs.images.items()}
            )
        inp = SpaceMouseInput() if device == "spacemouse" else KeyboardInput()

        def view(o, _a) -> None:
            import os

            if os.environ.get("DISPLAY"):
                import cv2
                import numpy as np

                cv2.imshow("tether teleop", np.hstack(list(o.images.values()))[..., ::-1])
                cv2.waitKey(1)

        try:
            res = TeleopSession(world, inp, ds, task, spec.instruction, view=view).run(
                num, between=lambda k: (console.print(f"episode {k + 1} done"), world.go_home())
            )
        finally:
            inp.close()
            world.close()
        console.print(
            f"kept {len(res.kept)} ({res.successes} successes), discarded {res.discarded}; dataset {out}"
        )
    except TetherError as exc:
        _fail(exc)
