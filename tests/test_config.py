import tomllib
from importlib import resources

import pytest

from tether.errors import ConfigError
from tether.sim.config import load_config, parse_config


def _default() -> dict:
    return tomllib.loads(resources.files("tether.sim.configs").joinpath("default.toml").read_text())


def test_default_config_reproduces_the_play_setup():
    cfg = load_config()
    assert cfg.fruit == "pineapple" and cfg.container == "bowl"
    assert {"left", "right", "wrist"} <= set(cfg.cameras)
    assert cfg.control_hz == 15
    assert set(cfg.variants) == {"apple", "strawberry", "basket", "cup"}
    straw, pine = cfg.objects["strawberry"], cfg.objects["pineapple"]
    assert straw.height < pine.height / 2
    assert cfg.objects["cup"].radius == pytest.approx(cfg.objects["bowl"].radius / 2)
    assert cfg.with_variant("apple").fruit == "apple"


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d["objects"]["bowl"].__setitem__("mass", -1), "objects.bowl.mass: must be > 0"),
        (lambda d: d["objects"]["bowl"].__setitem__("kind", "vase"), "objects.bowl.kind"),
        (lambda d: d["objects"]["bowl"].pop("radius"), "objects.bowl.radius: missing"),
        (lambda d: d["cameras"]["left"].__setitem__("width", 641), "cameras.left: width and height"),
        (lambda d: d["cameras"]["left"].pop("look_at"), "cameras.left.look_at: missing"),
        (lambda d: d["workspace"].__setitem__("min", [0, 0]), "workspace.min: must be a list of 3"),
        (lambda d: d["workspace"].__setitem__("mn", [0, 0, 0]), "workspace.mn: unknown field"),
        (lambda d: d["scene"].__setitem__("fruit", "banana"), "scene.fruit: no object named"),
        (lambda d: d["objects"]["apple"].__setitem__("colour", [1, 0, 0]), "objects.apple.colour"),
        (lambda d: d["table"].__setitem__("color", [2, 0, 0]), "table.color"),
        (lambda d: d["sim"].__setitem__("control_hz", 0), "sim.control_hz"),
        (lambda d: d["variants"].__setitem__("x", {"fruit": "bowl"}), "variants.x.fruit"),
        (lambda d: d["shelf"].__setitem__("y_range", [0.3, 0.3]),
         "shelf.y_range: must be [low, high] with low < high"),
        (lambda d: d["placement"].__setitem__("yaw_range", [10, -10]),
         "placement.yaw_range: must be [low, high] with low <= high"),
        (lambda d: d["placement"].__setitem__("distractors", -1), "placement.distractors: must be >= 0"),
    ],
)
def test_bad_config_names_the_field(mutate, message):
    data = _default()
    mutate(data)
    with pytest.raises(ConfigError) as err:
        parse_config(data)
    assert message in str(err.value)


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[sim\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


def test_unknown_variant():
    with pytest.raises(ConfigError, match=r"variants\.banana"):
        load_config().with_variant("banana")


def test_fingerprint_names_the_world_not_the_roles():
    cfg = load_config()
    assert cfg.fingerprint() == load_config().fingerprint()
    assert cfg.with_variant("cup").fingerprint() == cfg.fingerprint()  # variants share the world
    d = _default()
    d["objects"]["bowl"]["bottom_radius"] = 0.05
    assert parse_config(d).fingerprint() != cfg.fingerprint()
    d = _default()
    d["cameras"]["left"]["fovy"] = 55.0
    assert parse_config(d).fingerprint() != cfg.fingerprint()


def test_a_placement_range_may_be_a_single_value():
    """Objects are drawn from regions and the yaw range, so [v, v] fixes the value; the shelf's
    extent is a size and must not be empty (above)."""
    d = _default()
    d["placement"]["yaw_range"] = [0.0, 0.0]
    d["placement"]["regions"]["table"]["x"] = [0.4, 0.4]
    cfg = parse_config(d)
    assert cfg.yaw_range == (0.0, 0.0) and cfg.regions["table"].x == (0.4, 0.4)
