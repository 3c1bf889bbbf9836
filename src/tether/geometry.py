"""Pinhole cameras in OpenCV convention, projection, pixel rays and two-view triangulation.

Conventions: pixel (u, v) has its origin at the centre of the top-left pixel, u to the right and
v down. The camera frame has x right, y down, z forward (OpenCV). ``world_from_camera`` maps
camera-frame points to world coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tether.errors import CalibrationError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CameraCalibration:
    """Intrinsics ``K`` (3×3), extrinsics ``world_from_camera`` (4×4) and image size in pixels."""

    name: str
    K: FloatArray
    world_from_camera: FloatArray
    width: int
    height: int

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64)
        T = np.asarray(self.world_from_camera, dtype=np.float64)
        if K.shape != (3, 3):
            raise CalibrationError(f"camera {self.name!r}: K must be 3x3, got {K.shape}")
        if T.shape != (4, 4):
            raise CalibrationError(
                f"camera {self.name!r}: world_from_camera must be 4x4, got {T.shape}"
            )
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(T))):
            raise CalibrationError(f"camera {self.name!r}: calibration contains NaN or inf")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise CalibrationError(f"camera {self.name!r}: focal lengths must be positive")
        R = T[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise CalibrationError(f"camera {self.name!r}: world_from_camera is not a rigid pose")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise CalibrationError(f"camera {self.name!r}: image size must be positive")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "world_from_camera", T)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @property
    def camera_from_world(self) -> FloatArray:
        return invert_pose(self.world_from_camera)

    @property
    def center(self) -> FloatArray:
        """Camera centre in world coordinates."""
        return self.world_from_camera[:3, 3].copy()

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "K": self.K.tolist(),
            "world_from_camera": self.world_from_camera.tolist(),
            "width": self.width,
            "height": self.height,
            "convention": "opencv",
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CameraCalibration:
        try:
            return cls(
                name=str(data["name"]),
                K=np.asarray(data["K"], dtype=np.float64),
                world_from_camera=np.asarray(data["world_from_camera"], dtype=np.float64),
                width=int(data["width"]),
                height=int(data["height"]),
            )
        except KeyError as exc:
            raise CalibrationError(f"calibration is missing field {exc.args[0]!r}") from exc
        except (TypeError, ValueError) as exc:
            raise CalibrationError(f"calibration is malformed: {exc}") from exc


def invert_pose(T: ArrayLike) -> FloatArray:
    """Inverse of a rigid 4×4 transform."""
    T = np.asarray(T, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def intrinsics_from_fovy(fovy_deg: float, width: int, height: int) -> FloatArray:
    """Square-pixel intrinsics for a vertical field of view, principal point at the image centre."""
    f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def _as_points(points: ArrayLike, dim: int, what: str) -> tuple[FloatArray, bool]:
    p = np.asarray(points, dtype=np.float64)
    single = p.ndim == 1
    p = np.atleast_2d(p)
    if p.ndim != 2 or p.shape[1] != dim:
        raise ValueError(f"{what} must have shape (N, {dim}) or ({dim},), got {np.shape(points)}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what} contain NaN or inf")
    return p, single


def project(cam: CameraCalibration, points_world: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Project world points to pixels. Returns ``(pixels (N, 2), depth (N,))``.

    Points behind the camera get ``depth <= 0``; their pixels are meaningless.
    """
    p, single = _as_points(points_world, 3, "points")
    Tcw = cam.camera_from_world
    pc = p @ Tcw[:3, :3].T + Tcw[:3, 3]
    z = pc[:, 2]
    safe = np.where(np.abs(z) < 1e-12, 1e-12, z)
    uv = (pc[:, :2] / safe[:, None]) @ cam.K[:2, :2].T + cam.K[:2, 2]
    if single:
        return uv[0], z[:1]
    return uv, z


def pixel_rays(cam: CameraCalibration, pixels: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """World-frame rays through pixels: ``(origins (N, 3), unit directions (N, 3))``."""
    uv, _ = _as_points(pixels, 2, "pixels")
    homog = np.column_stack([uv, np.ones(len(uv))])
    d_cam = homog @ np.linalg.inv(cam.K).T
    R = cam.world_from_camera[:3, :3]
    d = d_cam @ R.T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.broadcast_to(cam.center, d.shape).copy()
    return o, d


def closest_points_between_rays(
    o1: ArrayLike, d1: ArrayLike, o2: ArrayLike, d2: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Closest points on two (batches of) rays ``o + s d`` (s ≥ 0 not enforced)."""
    o1, o2 = np.atleast_2d(o1).astype(float), np.atleast_2d(o2).astype(float)
    d1, d2 = np.atleast_2d(d1).astype(float), np.atleast_2d(d2).astype(float)
    w0 = o1 - o2
    a = np.einsum("ij,ij->i", d1, d1)
    b = np.einsum("ij,ij->i", d1, d2)
    c = np.einsum("ij,ij->i", d2, d2)
    d = np.einsum("ij,ij->i", d1, w0)
    e = np.einsum("ij,ij->i", d2, w0)
    denom = a * c - b * b
    parallel = denom < 1e-12
    denom = np.where(parallel, 1.0, denom)
    s = np.where(parallel, 0.0, (b * e - c * d) / denom)
    t = np.where(parallel, e / np.where(c == 0, 1.0, c), (a * e - b * d) / denom)
    return o1 + s[:, None] * d1, o2 + t[:, None] * d2


def triangulate_midpoint(
    cam_a: CameraCalibration,
    pixels_a: ArrayLike,
    cam_b: CameraCalibration,
    pixels_b: ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    """Triangulate pixel pairs as the midpoint of the closest points of their rays.

    Returns ``(points (N, 3), gaps (N,))`` where ``gap`` is the distance between the two rays,
    the triangulation error that decides feasibility.
    """
    pa, single = _as_points(pixels_a, 2, "pixels_a")
    pb, _ = _as_points(pixels_b, 2, "pixels_b")
    if len(pa) != len(pb):
        raise ValueError(f"pixel counts differ: {len(pa)} vs {len(pb)}")
    oa, da = pixel_rays(cam_a, pa)
    ob, db = pixel_rays(cam_b, pb)
    qa, qb = closest_points_between_rays(oa, da, ob, db)
    pts = 0.5 * (qa + qb)
    gaps = np.linalg.norm(qa - qb, axis=1)
    if single:
        return pts[0], gaps[:1]
    return pts, gaps


def point_to_ray_distance(points: ArrayLike, origins: ArrayLike, dirs: ArrayLike) -> FloatArray:
    """Distance from each point to the matching infinite line ``o + s d`` (d unit)."""
    p = np.atleast_2d(points).astype(float)
    o = np.atleast_2d(origins).astype(float)
    d = np.atleast_2d(dirs).astype(float)
    v = p - o
    along = np.einsum("ij,ij->i", v, d)
    return np.linalg.norm(v - along[:, None] * d, axis=1)


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> FloatArray:
    """OpenCV-convention ``world_from_camera`` for a camera at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, float)
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: view direction is parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T
