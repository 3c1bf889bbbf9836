"""The shared TOML field checks name the field in every error."""

import pytest

from tether.config_fields import choice, number, required, table, unknown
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
