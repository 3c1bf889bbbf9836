"""Challenge scene configs: every task's scene builds from the packaged file, errors name the field,
and the play scene (and its fingerprint) is untouched by them."""

from __future__ import annotations

import re
import tomllib
from importlib import resources

import pytest

from tether.errors import ConfigError
from tether.sim.challenge import CHALLENGE_TASK_NAMES
from tether.sim.challenge.config import (
    CabinetConfig,
    PodConfig,
    TapeConfig,
    WipeConfig,
    challenge_scene,
    parse_challenge,
    scene_for,
)
from tether.sim.config import load_config

# The play scene's fingerprint as main had it before challenge scenes existed: demos recorded
# in the play world must stay valid.
PLAY_FINGERPRINT = "cb36180736b8"


def _data() -> dict:
    return tomllib.loads(resources.files("tether.sim.configs").joinpath("challenge.toml").read_text())


def test_play_scene_is_unchanged() -> None:
    cfg = load_config()
    assert cfg.challenge is None
    assert cfg.fingerprint() == PLAY_FINGERPRINT


@pytest.mark.parametrize("task,cls", [("open-cabinet", CabinetConfig), ("hang-tape", TapeConfig),
                                      ("insert-pod", PodConfig), ("wipe-board", WipeConfig)])
def test_each_task_has_its_scene(task: str, cls: type) -> None:
    cfg = challenge_scene(task)
    assert cfg.challenge is not None and cfg.challenge.task == task
    assert isinstance(cfg.challenge.fixtures, cls)
    assert cfg.fingerprint() != PLAY_FINGERPRINT
    assert scene_for(task) == cfg


def test_scenes_differ_and_play_tasks_keep_the_play_world() -> None:
    prints = {challenge_scene(t).fingerprint() for t in CHALLENGE_TASK_NAMES}
    assert len(prints) == len(CHALLENGE_TASK_NAMES)
    assert scene_for("pineapple-table-bowl").challenge is None


def test_pod_scene_moves_its_cameras_closer() -> None:
    play, pod = load_config(), challenge_scene("insert-pod")
    assert pod.challenge is not None and set(pod.challenge.camera_overrides) == {"left", "right"}
    for cam in ("left", "right"):
        a, b = play.cameras[cam], pod.cameras[cam]
        assert b.look_at is not None and a.look_at is not None
        dist = lambda c: sum((p - q) ** 2 for p, q in zip(c.position, c.look_at, strict=True)) ** 0.5  # noqa: E731
        assert dist(b) < 0.7 * dist(a)
        assert (b.width, b.height) == (a.width, a.height)


def test_wrong_scene_for_a_task_is_an_error() -> None:
    with pytest.raises(ConfigError, match="open-cabinet scene, not hang-tape"):
        scene_for("hang-tape", challenge_scene("open-cabinet"))


@pytest.mark.parametrize("edit,message", [
    (lambda d: d["insert-pod"]["pod"].update(radius=-0.02), "insert-pod.pod.radius: must be > 0"),
    (lambda d: d["open-cabinet"]["cabinet"].update(knob="big"), "open-cabinet.cabinet.knob: unknown field"),
    (lambda d: d["hang-tape"]["tape"].update(inner_radius=0.05),
     "hang-tape.tape.inner_radius: must be below outer_radius"),
    (lambda d: d["wipe-board"]["wipe"].update(success_fraction=1.5), "success_fraction: must be at most 1"),
    (lambda d: d["wipe-board"]["wipe"].update(marks=2.5), "wipe-board.wipe.marks: must be an integer"),
    (lambda d: d["open-cabinet"]["cabinet"]["placement"].update(x=[0.7, 0.6]),
     "open-cabinet.cabinet.placement.x: must be [low, high] with low <= high, got [0.7, 0.6]"),
    (lambda d: d["insert-pod"]["pod"].update(radius=float("nan")), "insert-pod.pod.radius: must be finite"),
    (lambda d: d["insert-pod"]["pod"].update(machine_size=[0.1, -0.1, 0.1]),
     "insert-pod.pod.machine_size[1]: must be > 0"),
    (lambda d: d["wipe-board"]["wipe"].update(board_color=[1.2, 0, 0]),
     "wipe-board.wipe.board_color: colour components must be in [0, 1]"),
    (lambda d: d["insert-pod"].update(cameras=[]), "insert-pod.cameras: must be a table"),
    (lambda d: d["wipe-board"]["wipe"].pop("board"), "wipe-board.wipe.board: missing required field"),
    (lambda d: d.update(juggle={}), "juggle: unknown section"),
])
def test_bad_fields_are_named(edit, message: str) -> None:
    d = _data()
    edit(d)
    task = next((t for t in CHALLENGE_TASK_NAMES if t in message), "wipe-board")
    with pytest.raises(ConfigError, match=re.escape(message)):
        parse_challenge(d, task)


def test_unknown_task_and_camera(tmp_path) -> None:
    with pytest.raises(ConfigError, match="unknown challenge task 'juggle'"):
        parse_challenge(_data(), "juggle")
    text = resources.files("tether.sim.configs").joinpath("challenge.toml").read_text()
    p = tmp_path / "challenge.toml"
    p.write_text(text + '\n[insert-pod.cameras.top]\nposition = [0.0, 0.0, 1.0]\nlook_at = [0.5, 0.0, 0.0]\n')
    with pytest.raises(ConfigError, match=r"insert-pod\.cameras\.top: the base scene has no camera"):
        challenge_scene("insert-pod", path=p)
    with pytest.raises(ConfigError, match="challenge config not found"):
        challenge_scene("insert-pod", path=tmp_path / "missing.toml")
