"""The shared TOML field checks name the field in every error."""

import re

import pytest

from tether.config_fields import (
    box,
    choice,
    color,
    image_size,
    integer,
    interval,
    number,
    parse_toml,
    read_toml,
    required,
    table,
    unknown,
    vector,
)
from tether.errors import ConfigError


def test_errors_name_the_field():
    with pytest.raises(ConfigError, match=r"^objects\.bowl: must be a table, got list"):
        table([], "objects.bowl")
    with pytest.raises(ConfigError, match=r"^robot\.ipp: unknown field \(allowed: gripper, ip\)"):
        unknown({"ip": 1, "ipp": 2}, {"ip", "gripper"}, "robot")
    with pytest.raises(ConfigError, match=r"^ipp: unknown field"):
        unknown({"ipp": 2}, {"ip"}, "")
    with pytest.raises(ConfigError, match=r"^layout\.surfaces: missing required field"):
        required({}, "surfaces", "layout")
    with pytest.raises(ConfigError, match=r"^robot: missing required field"):
        required({}, "robot", "")
    with pytest.raises(ConfigError, match=r"^objects\.bowl\.mass: must be > 0, got -1\.0"):
        number(-1, "objects.bowl.mass", positive=True)
    with pytest.raises(ConfigError, match=r"must be a number, got True"):
        number(True, "x")
    with pytest.raises(ConfigError, match=r"^objects\.bowl\.mass: must be finite, got nan"):
        number(float("nan"), "objects.bowl.mass", positive=True)
    with pytest.raises(ConfigError, match=r"must be finite, got inf"):
        number(float("inf"), "x")
    with pytest.raises(ConfigError, match=r"^x: must be >= 2, got 1\.0"):
        number(1, "x", lo=2)
    with pytest.raises(ConfigError, match=r"^kind: must be one of box, cylinder; got 'ball'"):
        choice("ball", ("box", "cylinder"), "kind")


def test_good_values_pass_through():
    d = {"a": 1}
    assert table(d, "t") is d
    unknown(d, {"a"}, "t")
    assert required(d, "a", "t") == 1
    assert number(3, "n", positive=True, lo=1) == 3.0
    assert choice("box", ("box",), "k") == "box"



def test_integer_refuses_bools_floats_and_small_values():
    assert integer(16, "cameras.left.width", lo=16) == 16
    assert integer(-3, "n") == -3
    for bad in (True, 2.0, "2"):
        with pytest.raises(ConfigError, match=r"^sim\.control_hz: must be an integer, got "):
            integer(bad, "sim.control_hz")
    with pytest.raises(ConfigError, match=r"^cameras\.left\.width: must be >= 16, got 15$"):
        integer(15, "cameras.left.width", lo=16)


def test_vector_needs_n_finite_numbers_and_names_the_element():
    assert vector([1, 2.5, 0], 3, "p") == (1.0, 2.5, 0.0)
    assert vector((1, 2), 2, "p") == (1.0, 2.0)
    with pytest.raises(ConfigError, match=r"^robot\.home: must be a list of 7 numbers, got \[0, 0\]"):
        vector([0, 0], 7, "robot.home")
    with pytest.raises(ConfigError, match=r"^p: must be a list of 3 numbers, got 1"):
        vector(1, 3, "p")
    with pytest.raises(ConfigError, match=r"^p\[1\]: must be finite, got nan"):
        vector([0, float("nan"), 0], 3, "p")
    with pytest.raises(ConfigError, match=r"^p\[0\]: must be a number, got 'a'"):
        vector(["a", 0], 2, "p")
    with pytest.raises(ConfigError, match=r"^robot\.collision_force\[2\]: must be > 0, got 0\.0"):
        vector([1, 1, 0], 3, "robot.collision_force", positive=True)


def test_interval_orders_its_ends_and_only_a_drawn_range_may_be_a_point():
    assert interval([0.2, 1], "x") == (0.2, 1.0)
    with pytest.raises(ConfigError, match=r"^layout\.reach_x: must be \[low, high\] with low < high, "
                       r"got \[0\.9, 0\.2\]"):
        interval([0.9, 0.2], "layout.reach_x")
    # an extent (a surface, a shelf) cannot be empty ...
    with pytest.raises(ConfigError, match=r"^shelf\.y_range: must be \[low, high\] with low < high, "
                       r"got \[0\.3, 0\.3\]"):
        interval([0.3, 0.3], "shelf.y_range")
    # ... but a range values are drawn from may hold one value (a fixed yaw)
    assert interval([0, 0], "placement.yaw", allow_point=True) == (0.0, 0.0)
    with pytest.raises(ConfigError, match=r"^yaw: must be \[low, high\] with low <= high, "
                       r"got \[1\.0, 0\.0\]"):
        interval([1, 0], "yaw", allow_point=True)
    with pytest.raises(ConfigError, match=r"^x: must be a list of 2 numbers"):
        interval([1], "x")


def test_color_components_are_in_the_unit_interval():
    assert color([1, 0, 0.5], "c") == (1.0, 0.0, 0.5)
    with pytest.raises(ConfigError, match=r"^table\.color: colour components must be in \[0, 1\], "
                       r"got \[2\.0, 0\.0, 0\.0\]"):
        color([2, 0, 0], "table.color")
    with pytest.raises(ConfigError, match=r"^c: must be a list of 3 numbers"):
        color([1, 0], "c")


def test_toml_errors_name_the_file(tmp_path):
    assert parse_toml("a = 1", "<x>") == {"a": 1}
    with pytest.raises(ConfigError, match=r"^<tether>/x\.toml: not valid TOML: "):
        parse_toml("[a\n", "<tether>/x.toml")
    with pytest.raises(ConfigError, match=r"^cell config not found: .*nope\.toml$"):
        read_toml(tmp_path / "nope.toml", "cell config")
    p = tmp_path / "lib.toml"
    p.write_text("[tasks]\nx = 1\n")
    assert read_toml(p, "task library") == {"tasks": {"x": 1}}
    p.write_text("tasks = \n")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(p))}: not valid TOML"):
        read_toml(str(p), "task library")


def test_box_needs_each_min_below_its_max():
    assert box({"min": [0, 0, 0], "max": [1, 1, 1]}, "workspace") == ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    with pytest.raises(ConfigError, match=r"^workspace\.min\[2\]: must be below workspace\.max\[2\] "
                       r"\(1\.0 >= 1\.0\)"):
        box({"min": [0, 0, 1], "max": [1, 1, 1]}, "workspace")
    with pytest.raises(ConfigError, match=r"^workspace\.mins: unknown field"):
        box({"mins": [0, 0, 0], "min": [0, 0, 0], "max": [1, 1, 1]}, "workspace")
    with pytest.raises(ConfigError, match=r"^workspace\.max: missing required field"):
        box({"min": [0, 0, 0]}, "workspace")
    with pytest.raises(ConfigError, match=r"^workspace\.min: must be a list of 3 numbers"):
        box({"min": [0, 0], "max": [1, 1, 1]}, "workspace")
    with pytest.raises(ConfigError, match=r"^workspace: must be a table"):
        box([0, 1], "workspace")


def test_image_size_is_even_and_at_least_16_pixels():
    assert image_size({"width": 640, "height": 480}, "cameras.left") == (640, 480)
    with pytest.raises(ConfigError, match=r"^cameras\.left: width and height must be even .*got 641x480"):
        image_size({"width": 641, "height": 480}, "cameras.left")
    with pytest.raises(ConfigError, match=r"^cameras\.left\.height: must be >= 16, got 8"):
        image_size({"width": 640, "height": 8}, "cameras.left")
    with pytest.raises(ConfigError, match=r"^cameras\.left\.width: missing required field"):
        image_size({"height": 480}, "cameras.left")
