"""The drop-off check on synthetic images: a free spot passes, an occupied one is rejected."""

import numpy as np

from tether.dropoff import DropoffConfig, check_dropoffs, occupancy, release_waypoints
from tether.geometry import CameraCalibration, intrinsics_from_fovy, look_at, project

K = intrinsics_from_fovy(50.0, 320, 240)
CAMS = {
    "left": CameraCalibration("left", K, look_at([0.05, 0.8, 0.7], [0.6, 0.0, 0.1]), 320, 240),
    "right": CameraCalibration("right", K, look_at([0.05, -0.8, 0.7], [0.6, 0.1, 0.1]), 320, 240),
}
DROP = np.array([0.5, 0.0, 0.05])
CFG = DropoffConfig(enabled=True)


def _background(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(60, 200, (240, 320, 3), dtype=np.uint8)


def _paint(img: np.ndarray, cam: str, point: np.ndarray, half: int, color) -> np.ndarray:
    out = img.copy()
    u, v = np.round(project(CAMS[cam], point[None])[0][0]).astype(int)
    out[max(v - half, 0):v + half, max(u - half, 0):u + half] = color
    return out


def _scene(occupied: bool) -> tuple[dict, dict, dict]:
    first = {c: _background(i) for i, c in enumerate(CAMS)}
    last = {c: _paint(first[c], c, DROP, 14, (20, 40, 220)) for c in CAMS}  # the placed object
    now = {c: _paint(first[c], c, DROP, 10, (230, 200, 20)) if occupied else first[c].copy()
           for c in CAMS}
    return first, last, now


def test_release_waypoints_are_where_the_gripper_opens():
    g = np.array([0, 0, 1, 1, 1, 0, 0, 1, 0], float)
    actions = np.c_[np.zeros((9, 7)), g]
    idx = np.flatnonzero(np.diff(g) != 0) + 1  # [2, 5, 7, 8]
    assert release_waypoints(actions, idx) == [1, 3]


def test_free_spot_passes_and_occupied_spot_is_rejected():
    wp = np.array([[0.4, -0.1, 0.05], DROP])
    first, last, now = _scene(occupied=False)
    assert check_dropoffs(wp, [1], first, last, now, CAMS, CFG) is None
    first, last, now = _scene(occupied=True)
    reason = check_dropoffs(wp, [1], first, last, now, CAMS, CFG)
    assert reason is not None and "waypoint 1 is occupied" in reason


def test_one_view_alone_does_not_reject():
    wp = np.array([DROP])
    first, last, now = _scene(occupied=True)
    now["right"] = first["right"].copy()  # e.g. something in front of the spot in one camera only
    assert check_dropoffs(wp, [0], first, last, now, CAMS, CFG) is None


def test_a_demo_that_shows_nothing_placed_abstains():
    first, _, now = _scene(occupied=True)
    uv = project(CAMS["left"], DROP[None])[0][0]
    assert occupancy(first["left"], first["left"], now["left"], uv, 40.0, CFG) is None
    assert check_dropoffs(np.array([DROP]), [0], first, first, now, CAMS, CFG) is None
