"""The conditional U-Net: shapes, and the condition and timestep both change its output."""

import torch

from tether.learn.config import UNetConfig
from tether.learn.unet import ConditionalUnet1D


def test_shapes_and_conditioning():
    torch.manual_seed(0)
    net = ConditionalUnet1D(10, 7, UNetConfig(down_dims=(16, 32, 64), step_embed_dim=16))
    x = torch.randn(3, 16, 10)
    cond = torch.randn(3, 7)
    y = net(x, torch.tensor([0, 5, 9]), cond)
    assert y.shape == x.shape
    assert not torch.allclose(y, net(x, torch.tensor([0, 5, 9]), cond + 1.0))
    assert not torch.allclose(y, net(x, torch.tensor(50), cond))
    assert net(x[:1], torch.tensor(3), cond[:1]).shape == (1, 16, 10)  # scalar timestep broadcasts
