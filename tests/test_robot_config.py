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
    assert cell.layout is not None and cell.layout.table.name == "table" and cell.layout.table.z == 0.0
    assert cell.layout.reach_x == (0.3, 0.75) and cell.layout.in_reach([0.5, 0.0])


def test_layout_is_optional_and_keeps_its_order():
    d = _example()
    d.pop("layout")
    assert parse_cell_config(d).layout is None
    d = _example()
    d["layout"]["surfaces"].append({"name": "shelf", "z": 0.25, "x": [0.75, 0.95], "y": [-0.3, 0.3]})
    layout = parse_cell_config(d).layout
    assert [s.name for s in layout.surfaces] == ["table", "shelf"] and layout.surfaces[1].x == (0.75, 0.95)


ZONE = {"surface": "table", "role": "container", "x": [0.35, 0.55], "y": [-0.35, -0.2]}


def test_play_zones_parse_and_round_trip():
    from tether.robot.play import layout_from_json, layout_to_json

    d = _example()
    d["layout"]["zones"] = [ZONE]
    layout = parse_cell_config(d).layout
    assert layout.zone("table", "container").x == (0.35, 0.55) and layout.zone("table", "fruit") is None
    assert layout_from_json(layout_to_json(layout)) == layout
    d = _example()
    assert parse_cell_config(d).layout.zones == ()


def _surface(d: dict, **changes) -> None:
    d["layout"]["surfaces"][0].update(changes)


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
        (lambda d: d["layout"].pop("surfaces"), "layout.surfaces: missing required field"),
        (lambda d: d["layout"].__setitem__("surfaces", []), "layout.surfaces: must be a non-empty list"),
        (lambda d: _surface(d, name="bench"), "layout.surfaces[0].name: the first surface is the table"),
        (lambda d: _surface(d, z="low"), "layout.surfaces[0].z: must be a number"),
        (lambda d: _surface(d, z=1.5), "layout.surfaces[0].z: 1.5 m is outside the workspace"),
        (lambda d: _surface(d, x=[0.9, 0.2]), "layout.surfaces[0].x: must be [low, high]"),
        (lambda d: _surface(d, x=[0.5, 0.5]), "layout.surfaces[0].x: must be [low, high] with low < high"),
        (lambda d: d.__setitem__("control", {"hz": 0}), "control.hz: must be >= 1"),
        (lambda d: d["cameras"]["left"].__setitem__("fps", 30.0), "cameras.left.fps: must be an integer"),
        (lambda d: _surface(d, y=[0.1]), "layout.surfaces[0].y: must be a list of 2 numbers"),
        (lambda d: _surface(d, height=0.1), "layout.surfaces[0].height: unknown field"),
        (lambda d: d["layout"]["surfaces"].append({"name": "table", "z": 0.2, "x": [0, 1], "y": [0, 1]}),
         "layout.surfaces[1].name: two surfaces are named 'table'"),
        (lambda d: d["layout"]["surfaces"].append({"name": "shelf", "z": -0.01, "x": [0, 1], "y": [0, 1]}),
         "layout.surfaces[1].z: surfaces are listed lowest first"),
        (lambda d: d["layout"].__setitem__("reach_y", [-0.8, 0.3]),
         "layout.reach_y: [-0.8, 0.3] reaches beyond"),
        (lambda d: d["layout"].pop("reach_x"), "layout.reach_x: missing required field"),
        (lambda d: d["layout"].__setitem__("container_floor", -0.01), "layout.container_floor: must be >= 0"),
        (lambda d: d["layout"].__setitem__("reach", 1), "layout.reach: unknown field"),
        (lambda d: d["layout"].__setitem__("zones", [{**ZONE, "surface": "bench"}]),
         "layout.zones[0].surface: no surface named 'bench'"),
        (lambda d: d["layout"].__setitem__("zones", [{**ZONE, "x": [0.35, 1.5]}]),
         "layout.zones[0]: x [0.35, 1.5], y [-0.35, -0.2] reaches beyond the table's extent"),
        (lambda d: d["layout"].__setitem__("zones", [ZONE, ZONE]),
         "layout.zones[1]: a second zone for the container on the table"),
        (lambda d: d["layout"].__setitem__("zones", [{**ZONE, "colour": 1}]),
         "layout.zones[0].colour: unknown"),
        (lambda d: d["layout"].__setitem__("zones", [{**ZONE, "role": "fruits"}]),
         "layout.zones[0].role: must be one of fruit, container, got 'fruits'"),
        (lambda d: d["layout"].__setitem__("zones", [{**ZONE, "y": [-0.5, -0.2]}]),
         "layout.zones[0]: x [0.35, 0.55], y [-0.5, -0.2] reaches beyond the tasks' reach"),
    ],
)
def test_bad_fields_are_named(mutate, message):
    d = _example()
    mutate(d)
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        parse_cell_config(d)
