"""Learner configs: JSON round trip and errors that name the field."""

import json

import pytest

from tether.learn.config import DataConfig, EncoderConfig, PolicyConfig, TrainConfig, UNetConfig, from_dict
from tether.learn.errors import LearnError


def test_round_trip_through_json():
    cfg = PolicyConfig("pineapple-table-bowl", DataConfig(cameras=("left",), max_episodes=3),
                       EncoderConfig(name="cnn", channels=(8, 16)), UNetConfig(down_dims=(16, 32)))
    back = PolicyConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg and isinstance(back.data.cameras, tuple)


def test_unknown_field_is_named():
    d = PolicyConfig("t").to_dict()
    d["data"]["horizn"] = 16
    with pytest.raises(LearnError, match=r"config\.data: unknown field\(s\) horizn"):
        PolicyConfig.from_dict(d)


@pytest.mark.parametrize(("make", "match"), [
    (lambda: DataConfig(horizon=6), "must cover"),
    (lambda: DataConfig(horizon=18), "multiple of 4"),
    (lambda: DataConfig(cameras=()), "at least one camera"),
    (lambda: EncoderConfig(name="resnet"), "unknown encoder 'resnet'"),
    (lambda: UNetConfig(down_dims=(12, 24)), "multiples of groups"),
    (lambda: TrainConfig(ema_decay=1.0), "ema_decay"),
])
def test_bad_values_are_named(make, match):
    with pytest.raises(LearnError, match=match):
        make()


def test_train_config_from_dict():
    assert from_dict(TrainConfig, {"steps": 5}).steps == 5


def test_checkpoints_saved_before_the_head_setting_load_as_keypoints():
    d = PolicyConfig("t").to_dict()
    assert d["encoder"]["head"] == "flatten"  # today's default
    del d["encoder"]["head"]
    assert PolicyConfig.from_dict(d).encoder.head == "keypoints"
