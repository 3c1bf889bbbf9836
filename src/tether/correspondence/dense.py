"""The ``dense`` matcher: per-pixel descriptors of a small CNN trained in the simulated world.

The network (:mod:`tether.correspondence.dense_net`) was trained by ``benchmarks/train_matcher.py``
on renders of procedurally generated fruits and containers, with a pixel-level contrastive loss
whose correspondences come from the simulator: the same object moved and turned, and different
instances of a category mapped by relative position on the object. So it matches *where on the
object* a point is across instances (a pineapple's middle to an apple's), which SIFT and XFeat do
not. The evaluation variants (apple, strawberry, basket, cup) were held out of training.

Its weights ship inside the package (``weights/dense.pt``, float16, well under 1 MB) and load
from package data; nothing is downloaded. The image is halved before the network (which keeps
a decision fast on a CPU), so descriptors lie on a 4-pixel grid of the original image; the search
(change mask, coarse cells, bilinear refinement, back-match, caches) is the one shared with XFeat.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as nnf
from numpy.typing import NDArray

from tether.correspondence.dense_net import DenseDescriptorNet
from tether.correspondence.feature_cache import file_digest
from tether.correspondence.xfeat import DenseConfig, DenseMapMatcher, DescriptorMap, resolve_device

WEIGHTS_FILE = "dense.pt"
_MULTIPLE = 16  # the network's input must divide by this


def half_size(shape: tuple[int, ...]) -> tuple[int, int]:
    """cv2 (width, height) of the half-size image the network sees."""
    return max(1, round(shape[1] / 2)), max(1, round(shape[0] / 2))


def bundled_weights() -> Path:
    """The weights inside the installed package."""
    ref = importlib.resources.files("tether.correspondence").joinpath("weights", WEIGHTS_FILE)
    with importlib.resources.as_file(ref) as p:
        path = Path(p)
    if not path.is_file():
        raise FileNotFoundError(f"the dense matcher's weights are missing from the package ({path}); "
                                "train them with benchmarks/train_matcher.py")
    return path


class DenseMatcher(DenseMapMatcher):
    """Learned dense descriptors, matched with the shared dense-map search."""

    name = "dense"
    parallel_views = True  # state is per image (content-keyed caches); torch releases the GIL

    def __init__(self, config: DenseConfig | None = None, *, weights: str | Path | None = None,
                 device: str | None = None) -> None:
        super().__init__(config)
        path = Path(weights) if weights is not None else bundled_weights()
        blob = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(blob, dict) or "state" not in blob or "meta" not in blob:
            raise ValueError(f"{path}: not a dense-matcher weights file (expected 'state' and 'meta')")
        meta = blob["meta"]
        self.net = DenseDescriptorNet(int(meta["dim"]), tuple(meta["widths"]))
        self.net.load_state_dict({k: v.float() for k, v in blob["state"].items()})
        self.device = resolve_device(device)
        self.net.to(self.device).eval()
        self.meta = dict(meta)
        self.weights_digest = file_digest(path)

    def feature_description(self) -> dict[str, Any]:
        return {**super().feature_description(), "weights": self.weights_digest, "input": "half"}

    def compute_map(self, image: NDArray[np.uint8]) -> DescriptorMap:
        """Halve, pad right/bottom to a multiple of 16 (a resize would shift pixels), run."""
        h, w = image.shape[:2]
        half = cv2.resize(image, half_size(image.shape), interpolation=cv2.INTER_AREA)
        hh, hw = half.shape[:2]
        x = torch.from_numpy(np.ascontiguousarray(half)).permute(2, 0, 1)[None].float().to(self.device)
        ph, pw = (-hh) % _MULTIPLE, (-hw) % _MULTIPLE
        if ph or pw:
            x = nnf.pad(x, (0, pw, 0, ph), mode="replicate")
        fmap = self.net(x)[0]
        # the map spans the padded half image; in original pixels that is (hh + ph) * h / hh, ...
        extent = ((hh + ph) * h / hh, (hw + pw) * w / hw)
        return DescriptorMap(fmap, (h, w), extent)
