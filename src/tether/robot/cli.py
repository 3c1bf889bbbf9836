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
