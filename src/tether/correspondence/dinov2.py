"""Semantic correspondence from DINOv2 patch features (Hugging Face ``transformers``).

DINOv2 features match the *kind* of part (a fruit's top, a bowl's rim) across object instances,
which XFeat and SIFT cannot, but one feature covers a 14x14 patch. So the image is resized to a
whole number of patches (about ``resolution`` pixels on the long side), the patch grid is searched
by cosine similarity, and the best patch is refined by sampling the features bilinearly at image
resolution around it and taking a soft-argmax. The search (change mask, back-match, cache) is the
one shared with the XFeat backend.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as nnf
from numpy.typing import NDArray

from tether.correspondence.xfeat import DenseConfig, DenseMapMatcher, DescriptorMap, resolve_device

DEFAULT_MODEL = "facebook/dinov2-base"
_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


def _model_identity(model_id: str, model: Any) -> dict[str, Any]:
    """What identifies the weights: the hub revision, or a local folder's files (name, size,
    modification time; hashing a few hundred MB of weights would slow every start-up)."""
    folder = Path(model_id)
    if folder.is_dir():
        files = sorted((p.name, p.stat().st_size, p.stat().st_mtime_ns)
                       for p in folder.iterdir() if p.is_file())
        return {"folder": str(folder.resolve()), "files": files}
    return {"name": model_id, "revision": getattr(model.config, "_commit_hash", None)}


def _default_config() -> DenseConfig:
    # patches are coarse, so refine over 1.5 patches and average the top instead of a parabola
    return DenseConfig(refine_radius_px=16.0, refine_step_px=1.0, subpixel="softargmax")


class DinoV2Matcher(DenseMapMatcher):
    """Cosine-similarity matching of DINOv2 patch features, refined at image resolution."""

    name = "dinov2"

    def __init__(self, model: str | Path = DEFAULT_MODEL, config: DenseConfig | None = None, *,
                 resolution: int = 448, device: str | None = None,
                 local_files_only: bool = False) -> None:
        from transformers import AutoImageProcessor, AutoModel

        super().__init__(config or _default_config())
        if resolution < 14:
            raise ValueError("resolution must be at least one patch (14 px)")
        self.model_id = str(model)
        self.resolution = int(resolution)
        self.device = resolve_device(device)
        self.model = AutoModel.from_pretrained(self.model_id, local_files_only=local_files_only)
        self.model.to(self.device).eval()
        self.patch = int(getattr(self.model.config, "patch_size", 14))
        try:  # only the normalisation is taken: its resize and centre crop would move pixels
            proc = AutoImageProcessor.from_pretrained(self.model_id,
                                                      local_files_only=local_files_only)
            mean = getattr(proc, "image_mean", None) or _IMAGENET_MEAN
            std = getattr(proc, "image_std", None) or _IMAGENET_STD
        except (OSError, ValueError):  # a folder without preprocessor_config.json
            mean, std = _IMAGENET_MEAN, _IMAGENET_STD
        self.mean = torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1)
        self.std = torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1)
        self._model_identity = _model_identity(self.model_id, self.model)

    def feature_description(self) -> dict[str, Any]:
        return {**super().feature_description(), "model": self._model_identity,
                "resolution": self.resolution, "mean": self.mean.ravel().tolist(),
                "std": self.std.ravel().tolist()}

    def grid_size(self, h: int, w: int) -> tuple[int, int]:
        """Patch grid (rows, cols) for an image: long side about ``resolution`` pixels."""
        s = self.resolution / max(h, w)
        return max(1, round(h * s / self.patch)), max(1, round(w * s / self.patch))

    def compute_map(self, image: NDArray[np.uint8]) -> DescriptorMap:
        h, w = image.shape[:2]
        gh, gw = self.grid_size(h, w)
        net = cv2.resize(image, (gw * self.patch, gh * self.patch), interpolation=cv2.INTER_AREA)
        x = torch.from_numpy(np.ascontiguousarray(net)).permute(2, 0, 1)[None].float() / 255.0
        x = ((x - self.mean) / self.std).to(self.device)
        out = self.model(pixel_values=x)
        tokens = out.last_hidden_state[0]
        patches = tokens[-gh * gw :]  # after the class (and any register) tokens
        fmap = patches.T.reshape(-1, gh, gw)
        # the resize maps the whole image onto the whole grid, so the grid spans the image
        return DescriptorMap(nnf.normalize(fmap.float(), dim=0), (h, w), (float(h), float(w)))
