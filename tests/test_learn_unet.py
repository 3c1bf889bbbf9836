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


def test_film_table_for_all_steps_then_denoise_is_the_forward_pass():
    torch.manual_seed(0)
    net = ConditionalUnet1D(10, 7, UNetConfig(down_dims=(16, 32, 64), step_embed_dim=16)).eval()
    x, cond = torch.randn(2, 16, 10), torch.randn(2, 7)
    steps = torch.tensor([90, 40, 3])
    # the sampler's batch: every step for every condition, computed before the first step
    table = net.film_table(steps.repeat_interleave(2), cond.repeat(3, 1)).reshape(3, 2, -1)
    assert table.shape[-1] == sum(2 * b.second[0].out_channels for b in net.blocks())
    with torch.no_grad():
        for i, t in enumerate(steps):
            # batching the FiLM linears over steps changes float rounding only (~1e-6)
            torch.testing.assert_close(net.denoise(x, table[i]), net(x, t, cond), rtol=1e-5, atol=1e-5)
