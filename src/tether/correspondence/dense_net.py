"""A small fully convolutional network of dense per-pixel descriptors.

Plain 3x3 convolutions (fast on a CPU, unlike depthwise ones) in a U-shape: an encoder down to
1/16 of its input, whose receptive field spans a whole fruit or bowl, so a descriptor can say
*where on the object* a pixel is and not only what it looks like, and a decoder that merges every
scale back to 1/2 of its input. The matcher feeds it the camera image at half size, so its
descriptors lie on a 4-pixel grid of the original image and are refined below that by sampling.
"""

from __future__ import annotations

import torch
import torch.nn.functional as nnf
from torch import nn


def _conv(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, dilation, dilation=dilation), nn.ReLU(inplace=True))


class DenseDescriptorNet(nn.Module):
    """RGB image in 0..255, (B, 3, H, W) -> unit descriptors (B, dim, ceil(H/2), ceil(W/2)).

    H and W must be multiples of 16 (the matcher pads).
    """

    def __init__(self, dim: int = 32, widths: tuple[int, int, int, int] = (16, 32, 64, 96)) -> None:
        super().__init__()
        a, b, c, d = widths
        self.dim, self.widths = dim, widths
        self.enc2 = nn.Sequential(_conv(3, a, 2), _conv(a, a))
        self.enc4 = nn.Sequential(_conv(a, b, 2), _conv(b, b))
        self.enc8 = nn.Sequential(_conv(b, c, 2), _conv(c, c))
        self.enc16 = nn.Sequential(_conv(c, d, 2), _conv(d, d, dilation=2), _conv(d, d, dilation=4))
        self.dec8 = _conv(d + c, c)
        self.dec4 = _conv(c + b, b)
        self.dec2 = _conv(b + a, a)
        self.head = nn.Conv2d(a, dim, 1)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
                nn.init.zeros_(m.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = (x - 127.5) / 64.0
        e2 = self.enc2(x)
        e4 = self.enc4(e2)
        e8 = self.enc8(e4)
        e16 = self.enc16(e8)
        up = lambda t, ref: nnf.interpolate(t, size=ref.shape[-2:], mode="bilinear",  # noqa: E731
                                            align_corners=False)
        p = self.dec8(torch.cat([up(e16, e8), e8], 1))
        p = self.dec4(torch.cat([up(p, e4), e4], 1))
        p = self.dec2(torch.cat([up(p, e2), e2], 1))
        return nnf.normalize(self.head(p), dim=1)
