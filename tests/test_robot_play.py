"""Play at a real cell without the cell: the person's reset, the cell's identity, the settings
refused before the arm moves, the empty cell taken once and reused, and `tether play --world
franka`'s errors. The set-up and a short play run go through the simulated world as a World with
its truth withheld (the test plays the person); FrankaWorld itself is covered by test_robot_franka."""

from __future__ import annotations

import json
import tomllib
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
from typer.testing import CliRunner

from tether.cli import app
from tether.errors import ConfigError, TetherError
from tether.play.config import PlayConfig, check_or_save
from tether.robot.config import EXAMPLE_CELL, parse_cell_config
from tether.robot.play import (
    CELL_DIR,
    LAYOUT_NAME,
    OperatorReset,
    cell_play_loop,
    check_play_config,
    franka_play_loop,
    prepare_cell,
    world_info,
)
from tether.sim.perception import cell_layout, empty_cell_views
from tether.sim.play import SimReset
from tether.sim.robot import HOME_QPOS
from tether.tasks import TaskLibrary

CAMS = ("left", "right")
runner = CliRunner()


def test_operator_reset_sends_the_arm_home_then_waits_for_the_person():
    calls: list[str] = []

    class World:
        def go_home(self):
            calls.append("home")

    reset = OperatorReset(World(), ask=lambda msg: calls.append(msg) or "")
    reset(np.random.default_rng(0), "the pineapple fell off the table")
    assert calls[0] == "home" and "the pineapple fell off the table" in calls[1] and reset.resets == 1


def test_world_info_names_the_cell_and_its_calibration(tmp_path):
    cell = parse_cell_config(tomllib.loads(EXAMPLE_CELL), source="cell.toml", base=tmp_path)
    info = world_info(cell)
    assert info["kind"] == "franka" and info["robot"] == "fr3@172.16.0.2" and info["calibration"] == "none"
    (tmp_path / "calibration.json").write_text("{}")
    assert world_info(cell)["calibration"] != "none"


# --- what is refused before the arm is touched --------------------------------------------------


def _cell(tmp_path: Path, *, layout: bool = True, calibrated: bool = True):
    d = tomllib.loads(EXAMPLE_CELL)
    if not layout:
        d.pop("layout")
    if calibrated:
        (tmp_path / "calibration.json").write_text("{}")
    return parse_cell_config(d, source=str(tmp_path / "cell.toml"), base=tmp_path)


def _demos(tmp_path: Path) -> Path:
    from tether.data import EpisodeDataset

    root = tmp_path / "demos"
    EpisodeDataset.create(root, 15, {c: (48, 64) for c in CAMS})
    return root


def _flat(exc: pytest.ExceptionInfo) -> str:
    return " ".join(str(exc.value).split())


def test_play_settings_that_cannot_run_at_a_real_cell_are_named(tmp_path):
    cell, demos = _cell(tmp_path), _demos(tmp_path)
    with pytest.raises(TetherError, match="needs --demos DIR") as e:
        check_play_config(PlayConfig(out=tmp_path / "run"), cell)
    assert "tether demos teleop --world franka" in _flat(e)
    with pytest.raises(TetherError, match="not a demo dataset"):
        check_play_config(PlayConfig(out=tmp_path / "run", demos=tmp_path), cell)
    cfg = PlayConfig(out=tmp_path / "run", demos=demos, planner="symbolic", evaluator="sim",
                     correspondence="oracle")
    with pytest.raises(TetherError, match="no privileged truth") as e:
        check_play_config(cfg, cell)
    assert all(f in _flat(e) for f in ("planner 'symbolic'", "evaluator 'sim'", "correspondence 'oracle'"))
    assert "detector" not in _flat(e).split("Use")[0]  # the default detector (vision) is not named
    with pytest.raises(ConfigError, match=r"no \[layout\] section") as e:
        check_play_config(PlayConfig(out=tmp_path / "run", demos=demos), _cell(tmp_path, layout=False))
    assert "planner, fallback_planner, evaluator, detector" in _flat(e)
    # VLM planner and judge, no detector, no fallback: nothing needs the layout
    vlm = PlayConfig(out=tmp_path / "run", demos=demos, planner="gemini", fallback_planner=None,
                     evaluator="openai", detector="none")
    check_play_config(vlm, _cell(tmp_path, layout=False))
    (tmp_path / "calibration.json").unlink()
    with pytest.raises(TetherError, match="play needs calibrated cameras") as e:
        check_play_config(vlm, _cell(tmp_path, calibrated=False))
    assert "no calibration file at" in _flat(e)


def test_franka_play_refuses_before_it_connects(tmp_path):
    """The cell's robot address has no robot behind it: an error naming the component, not a
    connection failure, shows the check ran first."""
    cfg = PlayConfig(out=tmp_path / "run", demos=_demos(tmp_path), detector="sim")
    with pytest.raises(TetherError, match="detector 'sim'"):
        franka_play_loop(cfg, _cell(tmp_path), ask=lambda m: pytest.fail(f"asked: {m}"))
    assert not (tmp_path / "run").exists()
    d = tomllib.loads(EXAMPLE_CELL)
    d["tasks"] = {"library": "my_tasks.toml"}  # the cell's own library, when --library is not given
    cell = parse_cell_config(d, source="cell.toml", base=tmp_path)
    with pytest.raises(TetherError, match=r"task library not found: .*my_tasks\.toml"):
        franka_play_loop(replace(cfg, detector="vision"), cell, ask=lambda m: pytest.fail(f"asked: {m}"))


def _cli(*args: str) -> tuple[int, str]:
    r = runner.invoke(app, ["play", *args])
    return r.exit_code, " ".join(r.output.split())


def test_cli_play_franka_errors(tmp_path):
    cell = tmp_path / "cell.toml"
    cell.write_text(EXAMPLE_CELL)
    (tmp_path / "calibration.json").write_text("{}")
    out = str(tmp_path / "run")
    rc, text = _cli("--world", "moon", "--out", out)
    assert rc == 2 and "--world must be one of sim, franka" in text
    rc, text = _cli("--world", "franka", "--out", out)
    assert rc == 2 and "--world franka needs --config CELL.toml" in text
    rc, text = _cli("--world", "franka", "--config", str(cell), "--out", out, "--workers", "2")
    assert rc == 2 and "a Franka cell is one world" in text
    rc, text = _cli("--world", "franka", "--config", str(cell), "--out", out)
    assert rc == 2 and "needs --demos DIR" in text
    demos = str(_demos(tmp_path))
    rc, text = _cli("--world", "franka", "--config", str(cell), "--out", out, "--demos", demos,
                    "--planner", "symbolic")
    assert rc == 2 and "planner 'symbolic'" in text and "no privileged truth" in text
    rc, text = _cli("--world", "franka", "--config", str(tmp_path / "nope.toml"), "--out", out)
    assert rc == 2 and "cell config not found" in text
    assert not (tmp_path / "run").exists()


def test_play_help_names_the_real_defaults():
    r = runner.invoke(app, ["play", "--help"], env={"COLUMNS": "200"})
    text = " ".join(r.output.split())
    assert "--world" in text and "vision (the scene seen by both cameras)" in text
    assert "none (a person watches)" in text and "symbolic (privileged, sim only)" in text


# --- the empty cell, through a real World ---------------------------------------------------------


class SimPerson:
    """The test's person at a simulated cell: asked for the empty cell, takes every object off
    the table; asked anything else, lays out a scene from which a task of the library can run."""

    def __init__(self, world, library: TaskLibrary | None = None) -> None:
        self.world = world
        self.asked: list[str] = []
        self.found: list[dict[str, str]] = []  # the scene as the person found it, at each reset
        self.reset = SimReset(world.truth, library or TaskLibrary.default())

    def __call__(self, message: str) -> str:
        self.asked.append(message)
        if "empty cell" in message:
            for i, name in enumerate(self.world.object_names):
                self.world.set_object_pose(name, np.array([5.0 + i, 5.0, -2.0]))
            mujoco.mj_forward(self.world.model, self.world.data)
        else:
            self.found.append(self.world.truth.role_locations())
            self.reset(np.random.default_rng(len(self.asked)), message)
        return ""


def _away_from_home(world) -> None:
    start = world.hold_action()
    plan = np.repeat(start[None], 15, axis=0)
    plan[:, :3] += np.linspace(0, 1, 15)[:, None] * np.array([0.06, 0.05, -0.05])
    assert not world.execute(plan).aborted


def _changed(a: np.ndarray, b: np.ndarray) -> float:
    """The fraction of pixels more than 30 grey levels apart in some channel."""
    return float((np.abs(a.astype(float) - b.astype(float)).max(axis=2) > 30).mean())


def _never(message: str) -> str:
    raise AssertionError(f"the person was asked again: {message}")


def test_the_empty_cell_is_taken_once_with_the_arm_home_and_reused(camera_world, tmp_path):
    world = camera_world
    world.truth.reset_scene(np.random.default_rng(0))
    _away_from_home(world)
    assert np.abs(world.joint_positions() - HOME_QPOS).max() > 0.02
    layout, folder = cell_layout(world.config), tmp_path / CELL_DIR
    person = SimPerson(world)
    setup = prepare_cell(world, layout, folder, ask=person, cameras=CAMS)
    assert len(person.asked) == 1 and "empty cell" in person.asked[0]
    assert np.abs(world.joint_positions() - HOME_QPOS).max() < 0.02  # it went home before the pictures
    assert {p.name for p in folder.iterdir()} == {"left.png", "right.png", LAYOUT_NAME}
    assert json.loads((folder / LAYOUT_NAME).read_text())["cameras"] == list(CAMS)
    truly_empty = empty_cell_views(world, CAMS)  # the simulator's own empty cell, to judge against
    for c in CAMS:  # (the lights vary: a few grey levels everywhere; an object is many more)
        assert _changed(setup.backgrounds[c], truly_empty[c]) < 0.001
        assert np.array_equal(setup.calibrations[c].K, world.calibration(c).K)

    person.reset(np.random.default_rng(5), "objects back")  # play goes on: the table is not empty now
    with_objects = world.observe(list(CAMS)).images
    again = prepare_cell(world, layout, folder, ask=_never, cameras=CAMS)
    for c in CAMS:
        assert np.array_equal(again.backgrounds[c], setup.backgrounds[c])
        assert _changed(with_objects[c], again.backgrounds[c]) > 0.003  # the objects: about 1-5 % of a view

    with pytest.raises(TetherError, match=r"another layout \(layout.reach_x"):
        prepare_cell(world, replace(layout, reach_x=(0.3, 0.5)), folder, ask=_never, cameras=CAMS)
    with pytest.raises(TetherError, match="taken with cameras"):
        prepare_cell(world, layout, folder, ask=_never, cameras=("right", "left"))


def test_a_run_started_elsewhere_is_refused_before_the_person_is_asked(camera_world, tmp_path):
    out = tmp_path / "run"
    cfg = PlayConfig(out=out, demos=tmp_path / "demos")
    check_or_save(cfg, {"kind": "sim", "scene": "abc"})
    with pytest.raises(ConfigError, match=r"world: .*'sim'.*'franka'"):
        cell_play_loop(camera_world, cfg, cell_layout(camera_world.config), ask=_never,
                       world_info={"kind": "franka"})
    assert not (out / CELL_DIR).exists()


@pytest.mark.slow
def test_play_without_truth_sees_the_cell_it_set_up(play_demos, tmp_path):
    """The path `tether play --world franka` takes after connecting, in the simulated world with
    its truth withheld: the person clears the cell, then lays out the first scene; one attempt
    with the vision planner, judge and detector; the truth is read only here, to check what the
    estimator saw in the run's own empty-cell pictures."""
    from tether.play.record import LOG_NAME, read_log
    from tether.sim.world import SimWorld

    demos, lib = play_demos
    cfg = PlayConfig(out=tmp_path, attempts=1, seed=2, demos=demos, library=lib, demos_per_task=2)
    with SimWorld() as world:
        person = SimPerson(world, TaskLibrary.from_toml(lib))
        info = {"kind": "sim-as-cell"}
        loop = cell_play_loop(world, cfg, cell_layout(world.config), world_info=info, ask=person)
        try:
            stats = loop.run()
        finally:
            loop.close()
        assert [("empty cell" in m) for m in person.asked[:2]] == [True, False]
        recs = read_log(tmp_path / LOG_NAME)
        assert stats.attempts == 1 and stats.privileged_attempts == 0
        r = recs[0]
        assert r.truth is None and not r.privileged and r.plan.planner == "vision" and r.detector == "vision"
        assert r.seen_before is not None and set(r.seen_before) == {"fruit", "container"}
        # the scene the attempt left (the person reset it after, if the detector asked), as seen
        left = person.found[-1] if r.intervention else world.truth.role_locations()
        assert {k: v["location"] for k, v in r.seen.items()} == left
        # resumed: the saved empty cell, no question to the person, no new scene
        asked = len(person.asked)
        loop = cell_play_loop(world, cfg, cell_layout(world.config), world_info=info, ask=_never)
        loop.close()
        assert len(person.asked) == asked and loop.cell is not None
