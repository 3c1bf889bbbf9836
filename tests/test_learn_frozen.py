"""Frozen graphs: the same outputs as the module, one graph per argument signature, never a stale one."""

import warnings

import pytest
import torch
from torch import nn

from tether.learn.config import UNetConfig
from tether.learn.efficientnet import SameConv2d
from tether.learn.frozen import FrozenGraph
from tether.learn.unet import ConditionalUnet1D


def test_unet_graph_matches_the_module_bit_for_bit():
    torch.manual_seed(0)
    unet = ConditionalUnet1D(10, 24, UNetConfig(down_dims=(16, 32), step_embed_dim=16)).eval()
    graph = FrozenGraph(unet)
    x, cond = torch.randn(1, 16, 10), torch.randn(1, 24)
    with torch.inference_mode():
        for t in (torch.tensor(90), torch.tensor(3)):  # the step is an input, not baked in
            assert torch.equal(graph(x, t, cond), unet(x, t, cond))
    assert len(graph.graphs) == 1


def test_shapes_baked_into_a_trace_get_their_own_graph():
    # TensorFlow-style padding is computed from the input size: a graph traced at one size would
    # pad another size wrongly, so each size must get its own graph
    torch.manual_seed(0)
    conv = nn.Sequential(SameConv2d(3, 4, 3, stride=2), nn.BatchNorm2d(4)).eval()
    graph = FrozenGraph(conv, max_graphs=2)
    with torch.inference_mode():
        for h, w in ((12, 16), (11, 15), (12, 16), (7, 9)):
            x = torch.randn(2, 3, h, w)
            torch.testing.assert_close(graph(x), conv(x), rtol=1e-5, atol=1e-5)
    assert len(graph.graphs) == 2  # the third size ran the module itself (max_graphs)


def test_batch_norm_is_folded_into_the_graph():
    conv = nn.Sequential(nn.Conv2d(3, 4, 3), nn.BatchNorm2d(4)).eval()
    graph = FrozenGraph(conv)
    with torch.inference_mode():
        graph(torch.randn(1, 3, 8, 8))
    kinds = {n.kind() for n in next(iter(graph.graphs.values())).graph.nodes()}
    assert "aten::batch_norm" not in kinds


class ReturnsNoTensor(nn.Module):
    def forward(self, x: torch.Tensor):  # tracing needs tensor outputs
        return {"n": int(x.numel())}


def test_a_module_that_cannot_be_traced_runs_eagerly_with_a_warning():
    graph = FrozenGraph(ReturnsNoTensor())
    with pytest.warns(RuntimeWarning, match="could not trace ReturnsNoTensor"):
        assert graph(torch.zeros(3)) == {"n": 3}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert graph(torch.zeros(3)) == {"n": 3}  # warned once


def test_a_method_can_be_frozen_on_its_own():
    torch.manual_seed(0)
    unet = ConditionalUnet1D(10, 24, UNetConfig(down_dims=(16, 32), step_embed_dim=16)).eval()
    table, denoise = FrozenGraph(unet, method="film_table"), FrozenGraph(unet, method="denoise")
    x, t, cond = torch.randn(1, 16, 10), torch.tensor([7]), torch.randn(1, 24)
    with torch.inference_mode():
        film = table(t, cond)
        assert torch.equal(film, unet.film_table(t, cond))
        assert torch.equal(denoise(x, film), unet.denoise(x, film))
