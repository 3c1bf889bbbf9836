"""The three solves tether needs from board detections.

* intrinsics: ``calibrateCamera`` on the board's corners seen in several views;
* extrinsics from a board at known poses (one or more placements on the table): one PnP over all
  placements' corners in world coordinates gives the camera's pose in the robot base frame;
* hand-eye with the board held by the gripper: ``calibrateRobotWorldHandEye`` on the arm's TCP poses
  and the board's pose seen by the static camera, then both unknowns refined on the corners'
  reprojection, gives the camera in the base frame (and the board in the gripper).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from tether.calibration.board import Detection
from tether.errors import CalibrationError
from tether.geometry import invert_pose

FloatArray = NDArray[np.float64]


@dataclass
class IntrinsicsResult:
    K: FloatArray
    distortion: FloatArray  # OpenCV (k1, k2, p1, p2, k3)
    rms: float  # px, over all views
    per_view_rms: list[float]
    views: int
    image_size: tuple[int, int]
    board_poses: list[FloatArray] = field(default_factory=list)  # camera_from_board per view


def _pose(rvec: Any, tvec: Any) -> FloatArray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, float))[0]
    T[:3, 3] = np.asarray(tvec, float).ravel()
    return T


def _rms(a: FloatArray, b: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def calibrate_intrinsics(
    detections: Sequence[Detection], *, distortion: bool = True, min_views: int = 4
) -> IntrinsicsResult:
    """K (and lens distortion unless ``distortion=False``) from several views of the board."""
    dets = [d for d in detections if d is not None and len(d) >= 6]
    if len(dets) < min_views:
        raise CalibrationError(
            f"intrinsics need the board in at least {min_views} views with 6+ corners, "
            f"got {len(dets)}; tilt the board between views"
        )
    size = dets[0].image_size
    if any(d.image_size != size for d in dets):
        raise CalibrationError("intrinsics views differ in image size")
    flags = (
        0
        if distortion
        else (cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST)
    )
    obj = [d.object_points.astype(np.float32) for d in dets]
    img = [d.pixels.astype(np.float32) for d in dets]
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, None, None, flags=flags)
    per_view, poses = [], []
    for d, rv, tv in zip(dets, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(d.object_points, rv, tv, K, dist)
        per_view.append(_rms(proj.reshape(-1, 2), d.pixels))
        poses.append(_pose(rv, tv))
    return IntrinsicsResult(
        np.asarray(K, float), np.asarray(dist, float).ravel(), float(rms), per_view, len(dets), size, poses
    )


def board_pose(det: Detection, K: FloatArray, dist: FloatArray | None = None) -> tuple[FloatArray, float]:
    """camera_from_board for one detection and its reprojection error (px)."""
    d = np.zeros(5) if dist is None else dist
    ok, rv, tv = cv2.solvePnP(det.object_points, det.pixels, K, d, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise CalibrationError("solvePnP failed on the board")
    rv, tv = cv2.solvePnPRefineLM(det.object_points, det.pixels, K, d, rv, tv)
    proj, _ = cv2.projectPoints(det.object_points, rv, tv, K, d)
    return _pose(rv, tv), _rms(proj.reshape(-1, 2), det.pixels)


@dataclass
class ExtrinsicsResult:
    world_from_camera: FloatArray
    rms: float  # px over all corners used
    per_view_rms: list[float]
    corners: int
    board_in_gripper: FloatArray | None = None  # hand-eye only


def _to_world(T: FloatArray, pts: FloatArray) -> FloatArray:
    return pts @ T[:3, :3].T + T[:3, 3]


def extrinsics_from_known_boards(
    detections: Sequence[Detection],
    world_from_board: Sequence[FloatArray],
    K: FloatArray,
    dist: FloatArray | None = None,
) -> ExtrinsicsResult:
    """The camera pose from the board lying at known poses (one PnP over every placement's corners)."""
    if len(detections) != len(world_from_board) or not detections:
        raise CalibrationError("extrinsics need one known board pose per detection")
    d = np.zeros(5) if dist is None else dist
    # each placement's own PnP is a starting point; refine over all corners, keep the best fit
    best: ExtrinsicsResult | None = None
    for det, T in zip(detections, world_from_board, strict=True):
        T_cb, _ = board_pose(det, K, d)
        res = _refine(
            detections,
            [np.asarray(x, float) for x in world_from_board],
            K,
            d,
            np.asarray(T, float) @ invert_pose(T_cb),
        )
        if best is None or res.rms < best.rms:
            best = res
    assert best is not None
    return best


def hand_eye(
    detections: Sequence[Detection],
    base_from_gripper: Sequence[FloatArray],
    K: FloatArray,
    dist: FloatArray | None = None,
    min_views: int = 5,
) -> ExtrinsicsResult:
    """A static camera's pose from a board held by the gripper (eye-to-hand), with
    ``calibrateRobotWorldHandEye``: the board plays OpenCV's camera, the static camera its world."""
    if len(detections) != len(base_from_gripper):
        raise CalibrationError("hand-eye needs one TCP pose per detection")
    if len(detections) < min_views:
        raise CalibrationError(
            f"hand-eye needs at least {min_views} views, got {len(detections)}; move and "
            "turn the gripper between them"
        )
    d = np.zeros(5) if dist is None else dist
    cam_board = [board_pose(det, K, d)[0] for det in detections]
    board_cam = [invert_pose(T) for T in cam_board]  # OpenCV's "world to camera"
    gripper_base = [invert_pose(np.asarray(T, float)) for T in base_from_gripper]  # "base to gripper"
    R_cb, t_cb, R_bg, t_bg = cv2.calibrateRobotWorldHandEye(
        [T[:3, :3] for T in board_cam],
        [T[:3, 3].reshape(3, 1) for T in board_cam],
        [T[:3, :3] for T in gripper_base],
        [T[:3, 3].reshape(3, 1) for T in gripper_base],
        method=cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH,
    )
    cam_from_base = np.eye(4)
    cam_from_base[:3, :3], cam_from_base[:3, 3] = R_cb, np.ravel(t_cb)
    board_from_gripper = np.eye(4)
    board_from_gripper[:3, :3], board_from_gripper[:3, 3] = R_bg, np.ravel(t_bg)
    gripper_from_board = invert_pose(board_from_gripper)
    base_camera, gripper_board = _refine_hand_eye(
        detections, base_from_gripper, K, d, invert_pose(cam_from_base), gripper_from_board
    )
    res = _refine(
        detections, [np.asarray(T, float) @ gripper_board for T in base_from_gripper], K, d, base_camera
    )
    res.board_in_gripper = gripper_board
    return res


def _refine_hand_eye(
    detections: Sequence[Detection],
    base_from_gripper: Sequence[FloatArray],
    K: FloatArray,
    d: FloatArray,
    base_camera: FloatArray,
    gripper_board: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Both unknowns of the closed-form solution refined together on the corners' reprojection."""
    from scipy.optimize import least_squares

    def unpack(x: FloatArray) -> tuple[FloatArray, FloatArray]:
        return _pose(x[0:3], x[3:6]), _pose(x[6:9], x[9:12])

    def residuals(x: FloatArray) -> FloatArray:
        cam_base, grip_board = unpack(x)
        out = []
        for det, T in zip(detections, base_from_gripper, strict=True):
            P = _to_world(cam_base @ np.asarray(T, float) @ grip_board, det.object_points)
            proj, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, d)
            out.append((proj.reshape(-1, 2) - det.pixels).ravel())
        return np.concatenate(out)

    cb, gb = invert_pose(base_camera), gripper_board
    x0 = np.r_[
        cv2.Rodrigues(cb[:3, :3])[0].ravel(), cb[:3, 3], cv2.Rodrigues(gb[:3, :3])[0].ravel(), gb[:3, 3]
    ]
    sol = least_squares(residuals, x0, method="lm")
    cam_base, grip_board = unpack(sol.x)
    return invert_pose(cam_base), grip_board


def _refine(
    detections: Sequence[Detection],
    world_from_board: Sequence[FloatArray],
    K: FloatArray,
    d: FloatArray,
    world_from_camera: FloatArray,
) -> ExtrinsicsResult:
    pts = np.vstack(
        [_to_world(T, det.object_points) for det, T in zip(detections, world_from_board, strict=True)]
    )
    pix = np.vstack([det.pixels for det in detections])
    T_cw = invert_pose(world_from_camera)
    rv, tv = cv2.Rodrigues(T_cw[:3, :3])[0], T_cw[:3, 3].reshape(3, 1).copy()  # (3, 1): LM misreads (3,)
    rv, tv = cv2.solvePnPRefineLM(pts, pix, K, d, rv, tv)
    per_view = []
    for det, T in zip(detections, world_from_board, strict=True):
        proj, _ = cv2.projectPoints(_to_world(T, det.object_points), rv, tv, K, d)
        per_view.append(_rms(proj.reshape(-1, 2), det.pixels))
    proj, _ = cv2.projectPoints(pts, rv, tv, K, d)
    return ExtrinsicsResult(invert_pose(_pose(rv, tv)), _rms(proj.reshape(-1, 2), pix), per_view, len(pix))


def reproject(
    det: Detection,
    world_from_board: FloatArray,
    world_from_camera: FloatArray,
    K: FloatArray,
    dist: FloatArray | None = None,
) -> FloatArray:
    T_cw = invert_pose(world_from_camera)
    pts = _to_world(world_from_board, det.object_points)
    rv = cv2.Rodrigues(T_cw[:3, :3])[0]
    proj, _ = cv2.projectPoints(pts, rv, T_cw[:3, 3], K, np.zeros(5) if dist is None else dist)
    return proj.reshape(-1, 2)


def pose_error(a: FloatArray, b: FloatArray) -> tuple[float, float]:
    """Translation (m) and rotation (deg) between two 4x4 poses."""
    dR = a[:3, :3].T @ b[:3, :3]
    ang = float(np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1.0, 1.0))))
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])), ang
