"""The cell file: the example parses, bad fields are named."""

from __future__ import annotations

import tomllib

import pytest

from tether.errors import ConfigError
from tether.robot.config import EXAMPLE_CELL, load_cell_config, parse_cell_config


def _example() -> dict:
    return tomllib.loads(EXAMPLE_CELL)


def test_example_cell_parses(tmp_path):
    p = tmp_path / "cell.toml"
    p.write_text(EXAMPLE_CELL)
    cell = load_cell_config(p)
    assert cell.robot.ip == "172.16.0.2" and set(cell.cameras) == {"left", "right"}
    assert cell.calibration == tmp_path / "calibration.json" and cell.control_hz == 15
    assert cell.cameras["left"].intrinsics == "factory"


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d["robot"].__setitem__("home", [0, 0, 0]), "robot.home: must be a list of 7"),
        (lambda d: d["robot"].__setitem__("home", [0, -0.6, 0, -0.1, 0, 1.7, 0.785]), "robot.home[3]"),
        (lambda d: d["robot"].__setitem__("ipp", "1.2.3.4"), "robot.ipp: unknown field"),
        (lambda d: d["robot"].pop("ip"), "robot.ip: missing"),
        (lambda d: d["gripper"].__setitem__("grasp_force", 100), "gripper.grasp_force"),
        (lambda d: d["cameras"]["left"].pop("serial"), "cameras.left: a realsense camera needs a serial"),
        (lambda d: d["cameras"]["left"].__setitem__("driver", "zed"), "cameras.left.driver"),
        (lambda d: d["cameras"]["right"].__setitem__("serial", "000000000001"), "share a serial"),
        (lambda d: d["cameras"].pop("right"), "two calibrated static cameras"),
        (lambda d: d["workspace"].__setitem__("min", [0, 0, 2]), "workspace.min[2]"),
        (lambda d: d["limits"].__setitem__("max_speed", 1.0), "limits.max_speed"),
        (lambda d: d.__setitem__("robots", {}), "robots: unknown field"),
    ],
)
def test_bad_fields_are_named(mutate, message):
    d = _example()
    mutate(d)
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        parse_cell_config(d)
