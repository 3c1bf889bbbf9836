"""The ChArUco board: its spec, its printable image, finding its corners in an image, and drawing
what was found.

OpenCV 4.7+/5 API (``CharucoDetector.detectBoard``, ``Board.matchImagePoints``); the board frame is
OpenCV's: origin at the board's top-left corner, x along its columns, y down its rows, z into it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from tether.errors import CalibrationError

FloatArray = NDArray[np.float64]

@dataclass(frozen=True)
class CharucoSpec:
    squares: tuple[int, int] = (7, 5)  # columns, rows
    square_length: float = 0.04  # m
    marker_length: float = 0.03  # m
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if min(self.squares) < 2:
            raise CalibrationError(f"charuco board needs at least 2x2 squares, got {self.squares}")
        if not 0 < self.marker_length < self.square_length:
            raise CalibrationError(
                f"charuco marker_length {self.marker_length} must be in (0, "
                f"square_length {self.square_length})"
            )
        if not hasattr(cv2.aruco, self.dictionary):
            raise CalibrationError(f"unknown ArUco dictionary {self.dictionary!r} (e.g. DICT_5X5_100)")

    @property
    def size(self) -> tuple[float, float]:
        """Width and height of the board (m)."""
        return self.squares[0] * self.square_length, self.squares[1] * self.square_length

    def board(self) -> cv2.aruco.CharucoBoard:
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(tuple(self.squares), self.square_length, self.marker_length, d)

    def image(self, pixels_per_metre: float = 4000.0) -> NDArray[np.uint8]:
        """The printable board (grey, no margin): print it at exactly :attr:`size`."""
        w, h = self.size
        return self.board().generateImage(
            (round(w * pixels_per_metre), round(h * pixels_per_metre)), marginSize=0, borderBits=1
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "squares": list(self.squares),
            "square_length": self.square_length,
            "marker_length": self.marker_length,
            "dictionary": self.dictionary,
        }


@dataclass(frozen=True)
class Detection:
    """Board corners found in one image: pixels, their ids and their board-frame 3-D points."""

    pixels: FloatArray  # (N, 2)
    ids: NDArray[np.int32]  # (N,)
    object_points: FloatArray  # (N, 3) board frame
    markers: int
    image_size: tuple[int, int]  # width, height

    def __len__(self) -> int:
        return len(self.ids)


def detect(image: NDArray[np.uint8], spec: CharucoSpec, min_corners: int = 6) -> Detection | None:
    """The board's ChArUco corners in ``image`` (RGB or grey), or None when too few were found."""
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    board = spec.board()
    params = cv2.aruco.CharucoParameters()
    # markers missed at first are looked for again where the board says they are: on oblique,
    # distant boards this finds ~10 of 15 corners where the defaults find ~8. (Accepting corners
    # next to a single marker, minMarkers = 1, finds ~14 but their reprojection error is 5x worse.)
    params.tryRefineMarkers = True
    det = cv2.aruco.CharucoDetector(board, params)
    corners, ids, _mc, mids = det.detectBoard(grey)
    if ids is None or len(ids) < min_corners:
        return None
    obj, img = board.matchImagePoints(corners, ids)
    return Detection(
        pixels=img.reshape(-1, 2).astype(np.float64),
        ids=ids.ravel().astype(np.int32),
        object_points=obj.reshape(-1, 3).astype(np.float64),
        markers=0 if mids is None else len(mids),
        image_size=(grey.shape[1], grey.shape[0]),
    )



def draw_detection(
    image: NDArray[np.uint8], det: Detection | None, reprojected: FloatArray | None = None, label: str = ""
) -> NDArray[np.uint8]:
    """The image with the detected corners (green) and, when given, their reprojections (red)."""
    out = np.ascontiguousarray(image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2RGB))
    if det is not None:
        for (u, v), i in zip(det.pixels, det.ids, strict=True):
            cv2.circle(out, (round(u), round(v)), 4, (0, 220, 0), 1, cv2.LINE_AA)
            cv2.putText(
                out,
                str(int(i)),
                (round(u) + 4, round(v) - 4),
                cv2.FONT_HERSHEY_PLAIN,
                0.7,
                (0, 160, 0),
                1,
                cv2.LINE_AA,
            )
        if reprojected is not None:
            for u, v in reprojected:
                cv2.drawMarker(out, (round(u), round(v)), (230, 0, 0), cv2.MARKER_CROSS, 6, 1)
    if label:
        cv2.rectangle(out, (0, 0), (out.shape[1], 18), (0, 0, 0), -1)
        cv2.putText(out, label, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    return out
