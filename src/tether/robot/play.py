"""Play at a real cell: the person's reset, the cell's identity, the empty cell, and the loop.

``tether play --world franka`` calls :func:`franka_play_loop`: it checks the settings before the
arm is touched (demos given, no privileged component, a layout when vision components run), builds
the world from the cell file, takes the empty cell once per run (:func:`prepare_cell`) and hands
everything to :class:`tether.play.loop.PlayLoop` with ``reset=OperatorReset(world)`` and
``truth=None``: a real cell has no privileged truth, so the planner, judge and detector must be
ones that look at observations (vision, a VLM, or the ``none`` detector), and a person resets the
scene when the detector asks for one.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from tether.errors import ConfigError, TetherError
from tether.perception.cell import CellLayout, CellSetup, Surface, Zone
from tether.play.config import CONFIG_NAME, PlayConfig, settings_diff
from tether.play.loop import PlayLoop
from tether.play.record import AttemptRecord
from tether.play.stats import PlayStats
from tether.robot.config import CellConfig
from tether.viz import save_image
from tether.world import World

CELL_DIR = "cell"  # under the run folder: the empty cell's images and the layout they go with
LAYOUT_NAME = "layout.json"
EMPTY_FRAMES = 5  # frames per camera whose median is the empty cell (averages out sensor noise)
# what reads the simulator's truth, by PlayConfig field: none of it can run on a real cell
PRIVILEGED = {"planner": ("symbolic",), "fallback_planner": ("symbolic",), "evaluator": ("sim",),
              "detector": ("sim",), "correspondence": ("oracle",)}
VISION_FIELDS = ("planner", "fallback_planner", "evaluator", "detector")


class OperatorReset:
    """The resetter of a real cell (``tether.play.interventions.Resetter``): the arm goes home,
    then a person is told why the scene needs them and play waits until they press Enter."""

    def __init__(self, world: Any = None, ask: Callable[[str], str] = input) -> None:
        self.world = world
        self.ask = ask
        self.resets = 0

    def __call__(self, rng: np.random.Generator, cause: str) -> None:
        if self.world is not None:
            self.world.go_home()
        self.ask(f"the scene needs a person: {cause}. Put the objects where a task of the library can "
                 "start, step out of the workspace, then press Enter")
        self.resets += 1


def world_info(cell: CellConfig) -> dict[str, str]:
    """What identifies the cell in a play run's saved settings (a resume on another cell, or
    with another calibration, is flagged)."""
    calib = "none"
    if cell.calibration is not None and cell.calibration.is_file():
        calib = hashlib.sha1(cell.calibration.read_bytes()).hexdigest()[:12]
    return {"kind": "franka", "robot": f"{cell.robot.model}@{cell.robot.ip}", "cell": str(cell.source),
            "cameras": ",".join(f"{n}:{c.serial or c.source}" for n, c in cell.cameras.items()),
            "calibration": calib}


# --- the checks made before the arm is touched -------------------------------------------------


def check_play_config(config: PlayConfig, cell: CellConfig) -> None:
    """Refuse what cannot run at a real cell, naming it: no demos, a privileged component (there
    is no truth), vision components without the cell's layout, cameras without calibration."""
    if config.demos is None:
        raise TetherError("--world franka needs --demos DIR, demos of every task of the library recorded at "
                          "this cell: `tether demos teleop --world franka --config CELL.toml --task TASK "
                          "--out DIR`")
    if not (Path(config.demos) / "meta" / "info.json").is_file():
        raise TetherError(f"--demos {config.demos}: not a demo dataset (no meta/info.json); record one with "
                          "`tether demos teleop --world franka`")
    if config.library is not None and not Path(config.library).is_file():
        raise TetherError(f"task library not found: {config.library} (--library, or the cell's "
                          "[tasks] library)")
    bad = [f"{name} {getattr(config, name)!r}" for name, names in PRIVILEGED.items()
           if getattr(config, name) in names]
    if bad:
        raise TetherError(f"a real cell has no privileged truth, so these cannot run on it: "
                          f"{', '.join(bad)}. Use vision (the default), gemini or openai as planner and "
                          "judge, vision or none as detector, and dense, sift, xfeat or dinov2 "
                          "correspondences")
    vision = [name for name in VISION_FIELDS if getattr(config, name) == "vision"]
    if vision and cell.layout is None:
        raise ConfigError(f"{cell.source}: no [layout] section, which the vision {', '.join(vision)} need "
                          "(the table's height and extent, the reach box); `tether robot example-config` "
                          "shows one")
    if cell.calibration is None or not cell.calibration.is_file():
        where = "the cell file names no [calibration] file" if cell.calibration is None else \
            f"no calibration file at {cell.calibration}"
        raise TetherError(f"play needs calibrated cameras, but {where}: run `tether calibrate intrinsics` "
                          "and `tether calibrate extrinsics` (or hand-eye) first")


def _check_resumable(config: PlayConfig, info: dict[str, Any], allow_changed: bool) -> None:
    """The settings check of :class:`PlayLoop`, read-only and early: a run folder started with
    other settings is refused before the person is asked to clear the cell for it."""
    path = Path(config.out) / CONFIG_NAME
    if allow_changed or not path.is_file():
        return  # PlayLoop reports (or refuses) what changed
    try:
        saved = json.loads(path.read_text())
    except json.JSONDecodeError:
        return  # PlayLoop names the broken file
    diff = settings_diff(saved, {**config.to_json(), "world": info})
    if diff:
        raise ConfigError(f"{config.out} was started with other settings; resuming would mix two runs. "
                          f"Changed: {'; '.join(diff)}. Use another --out, or --allow-changed to go on "
                          "anyway")


# --- the empty cell ------------------------------------------------------------------------------


def layout_to_json(layout: CellLayout) -> dict[str, Any]:
    return asdict(layout)


def layout_from_json(d: dict[str, Any]) -> CellLayout:
    surfaces = tuple(Surface(s["name"], float(s["z"]), tuple(s["x"]), tuple(s["y"]))  # type: ignore[arg-type]
                     for s in d["surfaces"])
    zones = tuple(Zone(z["surface"], z["role"], tuple(z["x"]), tuple(z["y"]))  # type: ignore[arg-type]
                  for z in d.get("zones", []))
    return CellLayout(surfaces, tuple(d["reach_x"]), tuple(d["reach_y"]),  # type: ignore[arg-type]
                      container_floor=float(d["container_floor"]), zones=zones)


def _layout_diff(saved: CellLayout, now: CellLayout) -> list[str]:
    a, b = layout_to_json(saved), layout_to_json(now)
    return [f"layout.{k}: {a[k]!r} -> {b[k]!r}" for k in a if a[k] != b[k]]


def _load_image(path: Path) -> NDArray[np.uint8]:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise TetherError(f"{path}: not a readable image; delete {path.parent} to take the empty cell again")
    return np.ascontiguousarray(img[..., ::-1])


def prepare_cell(
    world: World,
    layout: CellLayout,
    folder: Path,
    *,
    ask: Callable[[str], str] = input,
    cameras: Sequence[str] | None = None,
    frames: int = EMPTY_FRAMES,
    log: Callable[[str], None] | None = None,
) -> CellSetup:
    """The cell's set-up for play's vision: the layout and the empty cell from two static cameras.

    On a run's first start the person is asked to clear the workspace, the arm goes home and each
    camera's empty view (the median of ``frames`` frames) is saved as ``folder/<camera>.png`` beside
    ``folder/layout.json`` (written last: it marks the set-up complete). A resumed run reuses them,
    and refuses a cell file whose layout or cameras changed since.
    """
    say = log or (lambda _m: None)
    names = tuple(cameras) if cameras is not None else tuple(world.cameras)[:2]
    if len(names) != 2:
        raise TetherError(f"the cell's set-up needs two static cameras, got {', '.join(names) or 'none'}")
    cams: tuple[str, str] = (names[0], names[1])
    meta = folder / LAYOUT_NAME
    if meta.is_file():
        saved = json.loads(meta.read_text())
        if saved.get("cameras") != list(cams):
            raise TetherError(f"{folder}: the empty cell was taken with cameras {saved.get('cameras')}, not "
                              f"{list(cams)}; delete {folder} to take it again")
        diff = _layout_diff(layout_from_json(saved["layout"]), layout)
        if diff:
            raise TetherError(f"{folder}: the empty cell was taken with another layout ({'; '.join(diff)}); "
                              f"delete {folder} to take it again with the cell file's")
        backgrounds = {c: _load_image(folder / f"{c}.png") for c in cams}
        obs = world.observe(list(cams))  # the calibrations, and a check that the cameras did not change
        for c in cams:
            if obs.images[c].shape != backgrounds[c].shape:
                raise TetherError(f"{folder / (c + '.png')}: {backgrounds[c].shape[:2]} pixels, but camera "
                                  f"{c!r} now gives {obs.images[c].shape[:2]}; delete {folder} to take it "
                                  "again")
        say(f"the empty cell from {folder}")
        return _setup(layout, backgrounds, obs.calibrations, cams)
    ask("play needs one picture of the empty cell: take every object off the table, step out of the "
        "workspace, then press Enter (the arm goes home)")
    home = world.go_home()
    if home.aborted:
        raise TetherError(f"the arm could not go home ({home.reason}); clear its errors (Desk) and retry")
    shots = [world.observe(list(cams)) for _ in range(max(frames, 1))]
    backgrounds = {c: np.median(np.stack([s.images[c] for s in shots]), axis=0).astype(np.uint8)
                   for c in cams}
    setup = _setup(layout, backgrounds, shots[-1].calibrations, cams)
    for c in cams:
        save_image(folder / f"{c}.png", backgrounds[c])
    tmp = meta.with_suffix(".tmp")
    tmp.write_text(json.dumps({"cameras": list(cams), "layout": layout_to_json(layout), "frames": len(shots),
                               "sizes": {c: list(backgrounds[c].shape[:2]) for c in cams}}, indent=2))
    tmp.replace(meta)
    say(f"took the empty cell: {', '.join(str(folder / (c + '.png')) for c in cams)}")
    return setup


def _setup(layout: CellLayout, backgrounds: dict[str, NDArray[np.uint8]], calibrations: Any,
           cams: tuple[str, str]) -> CellSetup:
    missing = [c for c in cams if c not in calibrations]
    if missing:
        raise TetherError(f"camera {missing[0]!r} has no calibration; run `tether calibrate` for it first")
    return CellSetup(layout, backgrounds, dict(calibrations), cams)


# --- the loop ------------------------------------------------------------------------------------


def cell_play_loop(
    world: World,
    config: PlayConfig,
    layout: CellLayout | None,
    *,
    world_info: dict[str, Any],
    ask: Callable[[str], str] = input,
    allow_changed: bool = False,
    on_attempt: Callable[[AttemptRecord, PlayStats], None] | None = None,
    log: Callable[[str], None] | None = None,
) -> PlayLoop:
    """Play in a world without truth, a person resetting it: the empty cell (when a ``layout``
    is given), then :class:`PlayLoop` with :class:`OperatorReset` and ``truth=None``."""
    _check_resumable(config, world_info, allow_changed)
    setup = None
    if layout is not None:
        setup = prepare_cell(world, layout, Path(config.out) / CELL_DIR, ask=ask, log=log)
    return PlayLoop(world, config, reset=OperatorReset(world, ask), truth=None, truth_detector=None,
                    cell=setup, world_info=world_info, allow_changed=allow_changed, on_attempt=on_attempt,
                    log=log)


def franka_play_loop(
    config: PlayConfig,
    cell: CellConfig,
    *,
    ask: Callable[[str], str] = input,
    allow_changed: bool = False,
    on_attempt: Callable[[AttemptRecord, PlayStats], None] | None = None,
    log: Callable[[str], None] | None = None,
) -> PlayLoop:
    """``tether play --world franka``: the settings checked, then the cell file's FrankaWorld
    playing (closed again if the loop cannot be set up). The cell's ``[tasks] library`` is the
    task library unless the config names one."""
    from tether.robot.franka import make_franka_world

    if config.library is None and cell.task_library is not None:
        config = replace(config, library=cell.task_library)
    check_play_config(config, cell)
    world = make_franka_world(cell, log=log)
    try:
        return cell_play_loop(world, config, cell.layout, world_info=world_info(cell), ask=ask,
                              allow_changed=allow_changed, on_attempt=on_attempt, log=log)
    except BaseException:
        world.close()
        raise
