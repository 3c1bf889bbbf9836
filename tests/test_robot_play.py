"""The real cell's play helpers: the person's reset, and the cell's identity for saved runs."""

from __future__ import annotations

import tomllib

import numpy as np

from tether.robot.config import EXAMPLE_CELL, parse_cell_config
from tether.robot.play import OperatorReset, world_info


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
