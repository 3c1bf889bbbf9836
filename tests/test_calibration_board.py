"""The ChArUco board: spec checks, and detection on the printable image seen in perspective."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tether.calibration.board import CharucoSpec, detect, draw_detection
from tether.errors import CalibrationError


def test_spec_is_checked():
    with pytest.raises(CalibrationError, match="marker_length"):
        CharucoSpec((6, 4), 0.07, 0.08)
    with pytest.raises(CalibrationError, match="unknown ArUco dictionary"):
        CharucoSpec((6, 4), 0.07, 0.05, "DICT_NOPE")
    assert CharucoSpec((6, 4), 0.07, 0.052).size == pytest.approx((0.42, 0.28))


def test_detects_every_inner_corner_of_a_board_seen_in_perspective():
    spec = CharucoSpec((6, 4), 0.07, 0.052, "DICT_4X4_50")
    board = spec.image(pixels_per_metre=1500)  # 630 x 420 px
    h, w = board.shape
    src = np.float32([[0, 0], [w, 0], [w, h], [0, h]])
    dst = np.float32([[60, 50], [560, 80], [600, 420], [30, 380]])
    img = cv2.warpPerspective(board, cv2.getPerspectiveTransform(src, dst), (640, 480), borderValue=128)
    det = detect(np.dstack([img] * 3), spec)
    assert det is not None and len(det) == 15 and det.image_size == (640, 480)
    # the corners lie where the homography puts the board's corner points
    H = cv2.getPerspectiveTransform(src, dst)
    expected = cv2.perspectiveTransform((det.object_points[:, :2] * 1500).reshape(-1, 1, 2), H).reshape(-1, 2)
    assert np.abs(det.pixels - expected).max() < 1.0
    assert detect(np.full((480, 640, 3), 128, np.uint8), spec) is None
    pic = draw_detection(np.dstack([img] * 3), det, det.pixels, "view 1")
    assert pic.shape == (480, 640, 3) and (pic != np.dstack([img] * 3)).any()
