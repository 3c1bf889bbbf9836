"""Image encoders: output shapes, keypoints that point at what is bright, random crops only in training."""

import numpy as np
import torch

from tether.learn.config import EncoderConfig
from tether.learn.encoders import SpatialSoftmax, make_encoder, resize_frames


def test_spatial_softmax_finds_the_peak():
    ss = SpatialSoftmax(1, 1)
    with torch.no_grad():
        ss.project.weight.fill_(1.0)
        ss.project.bias.zero_()
        ss.log_temperature.fill_(-3.0)  # sharp
    x = torch.zeros(1, 1, 9, 17)
    x[0, 0, 2, 12] = 5.0
    kp = ss(x)[0]
    assert abs(kp[0] - (12 / 16 * 2 - 1)) < 0.05 and abs(kp[1] - (2 / 8 * 2 - 1)) < 0.05


def test_cnn_head_shapes_and_crops():
    enc = make_encoder(EncoderConfig(name="cnn", channels=(8, 16), keypoints=4, features=12), (48, 64))
    frames = np.random.default_rng(0).integers(0, 255, (5, 96, 128, 3), dtype=np.uint8)
    items = enc.precompute(frames)
    assert items.shape == (5, 48, 64, 3) and items.dtype == np.uint8 and enc.item_shape == (48, 64, 3)
    x = torch.from_numpy(items)
    enc.head.eval()
    a, b = enc.head(x), enc.head(x)
    assert a.shape == (5, 12) and torch.equal(a, b)  # centre crop: deterministic
    enc.head.train()
    torch.manual_seed(0)
    assert not torch.equal(enc.head(x), enc.head(x))  # random crops differ


def test_frozen_encoder_stores_maps_and_trains_only_its_head():
    cfg = EncoderConfig(name="efficientnet-lite0", head="keypoints", keypoints=4, features=12)
    enc = make_encoder(cfg, (48, 64))
    items = enc.precompute(np.zeros((3, 480, 640, 3), np.uint8))
    assert items.shape == (3, 40, 6, 8) and items.dtype == np.float16 and enc.item_shape == (40, 6, 8)
    assert enc.head(torch.from_numpy(items).float()).shape == (3, 12)
    assert "lite0-b4-48x64" in enc.cache_key
    n_head = sum(p.numel() for p in enc.head.parameters())
    assert n_head < 10_000  # the 4.7 M trunk parameters are not in it


def test_resize_keeps_matching_sizes():
    f = np.zeros((2, 48, 64, 3), np.uint8)
    assert resize_frames(f, (48, 64)) is not None and resize_frames(f, (24, 32)).shape == (2, 24, 32, 3)


def test_flatten_head_reads_every_position_and_shares_the_cache():
    cfg = EncoderConfig(name="efficientnet-lite0", head="flatten", flat_channels=2, features=12)
    enc = make_encoder(cfg, (48, 64))
    assert enc.cache_key == make_encoder(EncoderConfig(name="efficientnet-lite0"), (48, 64)).cache_key
    maps = torch.randn(3, 40, 6, 8)
    out = enc.head(maps)
    assert out.shape == (3, 12)
    # a change at one position only moves the output (position is in the weights, not pooled away)
    moved = maps.clone()
    moved[:, :, 5, 7] += 3.0
    assert not torch.allclose(enc.head(moved), out)
    assert sum(p.numel() for p in enc.head.parameters()) == 80 + 40 * 2 + 2 + 2 * 6 * 8 * 12 + 12


def test_unknown_head_is_a_clear_error():
    import pytest

    from tether.learn.errors import LearnError

    with pytest.raises(LearnError, match=r"encoder\.head"):
        EncoderConfig(head="pool")
