"""Where in 3-D two calibrated silhouettes agree: a voxel visual hull over the cell's volume.

Every voxel centre is projected once into each static camera (the cameras do not move), so a
hull is two array lookups. With two views the hull is the intersection of two silhouette cones:
tight across each view's line of sight, longer along the bisector, and with a short phantom
below an object that stands above the table. Good to about a centimetre in x-y, which is what
telling table, shelf and container apart needs; the top of an object is its most reliable height.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from tether.geometry import CameraCalibration, project

BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class Blob:
    """The largest connected part of a hull: its voxel centres and summary numbers."""

    points: NDArray[np.float64]  # (N, 3) voxel centres
    voxel: float

    @property
    def centroid(self) -> NDArray[np.float64]:
        return self.points.mean(axis=0)

    @property
    def top(self) -> float:
        return float(np.percentile(self.points[:, 2], 97)) + self.voxel / 2

    @property
    def bottom(self) -> float:
        return float(self.points[:, 2].min()) - self.voxel / 2

    @property
    def radius(self) -> float:
        """Half the horizontal extent (mean of x and y)."""
        ext = np.percentile(self.points[:, :2], 97, axis=0) - np.percentile(self.points[:, :2], 3, axis=0)
        return float(ext.mean() / 2 + self.voxel / 2)


class VoxelGrid:
    """Voxel centres over a box and their pixel in each camera (−1 where it is not seen)."""

    def __init__(self, lo: NDArray[np.float64], hi: NDArray[np.float64], voxel: float,
                 calibrations: Mapping[str, CameraCalibration]) -> None:
        self.voxel = float(voxel)
        self.lo = np.asarray(lo, float)
        self.shape = tuple(int(np.ceil((h - lo_) / voxel)) for lo_, h in zip(self.lo, hi, strict=True))
        axes = [self.lo[i] + (np.arange(n) + 0.5) * voxel for i, n in enumerate(self.shape)]
        gx, gy, gz = np.meshgrid(*axes, indexing="ij")
        self.centers = np.c_[gx.ravel(), gy.ravel(), gz.ravel()]
        self.pixel: dict[str, NDArray[np.int64]] = {}
        for cam, cal in calibrations.items():
            uv, depth = project(cal, self.centers)
            u, v = np.round(uv[:, 0]).astype(np.int64), np.round(uv[:, 1]).astype(np.int64)
            ok = (depth > 0) & (u >= 0) & (v >= 0) & (u < cal.width) & (v < cal.height)
            self.pixel[cam] = np.where(ok, v * cal.width + u, -1)

    def hull(self, masks: Mapping[str, BoolArray]) -> BoolArray:
        """Voxels whose projection lies inside the mask in every given camera."""
        inside = np.ones(len(self.centers), bool)
        for cam, mask in masks.items():
            idx = self.pixel[cam]
            flat = mask.ravel()
            inside &= (idx >= 0) & flat[np.maximum(idx, 0)]
        return inside

    def largest_blob(self, inside: BoolArray, min_voxels: int = 4) -> Blob | None:
        """The largest 26-connected component of a hull, or None when it is too small."""
        vol = inside.reshape(self.shape)
        labels, n = ndimage.label(vol, structure=np.ones((3, 3, 3)))
        if n == 0:
            return None
        sizes = np.bincount(labels.ravel())[1:]
        k = int(np.argmax(sizes)) + 1
        if sizes[k - 1] < min_voxels:
            return None
        return Blob(self.centers[(labels == k).ravel()], self.voxel)
