"""The calibration procedures behind ``tether calibrate``, on any :class:`~tether.world.World`.

Each procedure collects views of the ChArUco board through ``world.observe`` (and, for hand-eye,
moves the arm with ``world.execute``), solves, and returns a typed result with every view's
detection and reprojection error, which :func:`picture` draws. Who puts the board where a view
needs it is a :class:`BoardHandler`: a person at a real cell (:class:`OperatorBoard`), the
simulator in sim (``tether.sim.charuco.SimBoard``). Nothing here reads a world's own
calibration: an observation's calibrations are what is being measured.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from tether.calibration.board import CharucoSpec, Detection, detect, draw_detection
from tether.calibration.solve import (
    ExtrinsicsResult,
    IntrinsicsResult,
    calibrate_intrinsics,
    extrinsics_from_known_boards,
    hand_eye,
    reproject,
)
from tether.errors import CalibrationError
from tether.geometry import CameraCalibration
from tether.rotations import angle_between, euler_quat, quat_multiply, quat_to_matrix, slerp
from tether.world import World

FloatArray = NDArray[np.float64]

MOVE_SPEED = 0.1  # m/s of the TCP between hand-eye poses
TURN_SPEED = 0.5  # rad/s
HOLD_S = 0.5  # s the last pose of each move is held, so the arm is still when the view is taken


class BoardHandler(Protocol):
    """Whoever puts the board where the next view needs it."""

    def show(self, camera: str, view: int, views: int) -> None:
        """Hold the board in front of ``camera``, at a new distance and tilt for each view."""
        ...

    def place(self, world_from_board: FloatArray, placement: int, placements: int) -> None:
        """Lay the board at its known pose (robot base frame, board frame as OpenCV's)."""
        ...

    def hold_in_gripper(self) -> None:
        """Put the board between the fingers (they close on it next)."""
        ...


class OperatorBoard:
    """A person moves the board: each step says what to do and waits for Enter."""

    def __init__(self, ask: Callable[[str], str] = input) -> None:
        self.ask = ask

    def show(self, camera: str, view: int, views: int) -> None:
        self.ask(f"[{view + 1}/{views}] hold the board in front of camera {camera!r}, tilted a new way "
                 "(fill a different part of the image each time), then press Enter")

    def place(self, world_from_board: FloatArray, placement: int, placements: int) -> None:
        p = np.round(world_from_board[:3, 3], 4).tolist()
        self.ask(f"[{placement + 1}/{placements}] lay the board with its origin corner at {p} m "
                 "(robot base frame) as measured, then press Enter")

    def hold_in_gripper(self) -> None:
        self.ask("put the board between the open fingers (the gripper closes on it), then press Enter")


@dataclass(frozen=True)
class View:
    """One look at the board by one camera: the image, what was found, and the poses it needs."""

    camera: str
    image: NDArray[np.uint8]
    detection: Detection | None
    world_from_board: FloatArray | None = None  # known placements
    base_from_tcp: FloatArray | None = None  # hand-eye: where the arm said the TCP was


@dataclass
class CameraResult:
    """What one procedure found for one camera."""

    camera: str
    method: str  # "intrinsics", "known-board" or "hand-eye"
    views: list[View]
    K: FloatArray
    distortion: FloatArray
    rms: float  # px over all corners used
    per_view_rms: list[float]  # one per view with a detection
    world_from_camera: FloatArray | None = None
    board_in_gripper: FloatArray | None = None
    camera_from_board: list[FloatArray] = field(default_factory=list)  # intrinsics: per used view
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def used(self) -> list[View]:
        return [v for v in self.views if v.detection is not None]

    @property
    def corners(self) -> int:
        return int(sum(len(v.detection) for v in self.used if v.detection is not None))

    def calibration(self) -> CameraCalibration:
        if self.world_from_camera is None:
            raise CalibrationError(f"camera {self.camera!r}: intrinsics only; run an extrinsics step")
        h, w = self.views[0].image.shape[:2]
        return CameraCalibration(self.camera, self.K, self.world_from_camera, w, h)

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "method": self.method,
            "views": len(self.views),
            "views_used": len(self.used),
            "corners": self.corners,
            "rms_px": round(self.rms, 4),
            "per_view_rms_px": [round(r, 4) for r in self.per_view_rms],
            "K": np.round(self.K, 4).tolist(),
            "distortion": np.round(self.distortion, 6).tolist(),
        }
        if self.world_from_camera is not None:
            out["world_from_camera"] = np.round(self.world_from_camera, 6).tolist()
        if self.board_in_gripper is not None:
            out["board_in_gripper"] = np.round(self.board_in_gripper, 6).tolist()
        return {**out, **self.extra}


def _require(views: list[View], n: int, what: str) -> list[Detection]:
    dets = [v.detection for v in views if v.detection is not None]
    if len(dets) < n:
        cam = views[0].camera if views else "?"
        raise CalibrationError(f"camera {cam!r}: the board was found in {len(dets)} of {len(views)} "
                               f"{what} views; at least {n} are needed (is it in view, lit, flat?)")
    return dets


# --- intrinsics --------------------------------------------------------------------------------


def intrinsics(world: World, camera: str, spec: CharucoSpec, board: BoardHandler, *, views: int = 12,
               distortion: bool = True, min_views: int = 6) -> CameraResult:
    """K (and lens distortion unless ``distortion=False``) from ``views`` looks at the board."""
    if camera not in world.cameras:
        raise CalibrationError(f"unknown camera {camera!r}; the world has {', '.join(world.cameras)}")
    taken = []
    for i in range(views):
        board.show(camera, i, views)
        img = world.observe([camera]).images[camera]
        taken.append(View(camera, img, detect(img, spec)))
    dets = _require(taken, min_views, "intrinsics")
    res: IntrinsicsResult = calibrate_intrinsics(dets, distortion=distortion, min_views=min_views)
    return CameraResult(camera, "intrinsics", taken, res.K, res.distortion, res.rms, res.per_view_rms,
                        camera_from_board=list(res.board_poses))


# --- extrinsics from a board at known poses ----------------------------------------------------


def known_board(world: World, cameras: Sequence[str], spec: CharucoSpec, board: BoardHandler,
                placements: Sequence[FloatArray],
                lenses: Mapping[str, tuple[FloatArray, FloatArray]]) -> dict[str, CameraResult]:
    """Each camera's pose in the robot base frame from the board lying at ``placements``
    (world_from_board, 4x4); ``lenses`` gives each camera's K and distortion."""
    if not placements:
        raise CalibrationError("extrinsics need at least one known board pose")
    taken: dict[str, list[View]] = {c: [] for c in cameras}
    for i, T in enumerate(placements):
        board.place(np.asarray(T, float), i, len(placements))
        obs = world.observe(list(cameras))
        for c in cameras:
            img = obs.images[c]
            taken[c].append(View(c, img, detect(img, spec), world_from_board=np.asarray(T, float)))
    out = {}
    for c in cameras:
        K, dist = _lens(lenses, c)
        used = [v for v in taken[c] if v.detection is not None]
        _require(taken[c], 1, "known-board")
        ext = extrinsics_from_known_boards([v.detection for v in used],  # type: ignore[misc]
                                           [v.world_from_board for v in used], K, dist)  # type: ignore[misc]
        out[c] = _from_extrinsics(c, "known-board", taken[c], K, dist, ext)
    return out


# --- hand-eye ----------------------------------------------------------------------------------


def hand_eye_poses(center: Sequence[float], n: int, *, spread: Sequence[float] = (0.08, 0.10, 0.06),
                   tilt_deg: float = 20.0, yaw_deg: float = 40.0, seed: int = 0,
                   down: Sequence[float] = (0.0, 1.0, 0.0, 0.0)) -> list[tuple[FloatArray, FloatArray]]:
    """``n`` TCP poses around ``center``: positions within ``spread`` (m), the gripper pointing
    down (``down``, w-x-y-z) tilted up to ``tilt_deg`` about x and y and turned up to ``yaw_deg``.
    Hand-eye needs rotations about different axes; these give them."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        pos = np.asarray(center, float) + rng.uniform(-1, 1, 3) * np.asarray(spread, float)
        tilt = rng.uniform(-1, 1, 3) * [tilt_deg, tilt_deg, yaw_deg]
        turn = euler_quat("xyz", np.radians(tilt))
        out.append((pos, quat_multiply(turn, np.asarray(down, float))))
    return out


def move_plan(start: FloatArray, position: FloatArray, quat: FloatArray, hz: float, gripper: float
              ) -> FloatArray:
    """A smooth (minimum-jerk) TCP path from the action ``start`` to a pose, then held."""
    d = float(np.linalg.norm(position - start[:3]))
    ang = angle_between(start[3:7], quat)
    n = max(int(np.ceil(max(d / MOVE_SPEED, ang / TURN_SPEED) * hz)), 2)
    s = np.linspace(0, 1, n)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    pos = start[:3] + s[:, None] * (position - start[:3])
    quats = slerp(start[3:7], quat, s)
    hold = int(round(HOLD_S * hz))
    path = np.c_[pos, quats, np.full(n, gripper)]
    return np.vstack([path, np.repeat(path[-1:], hold, axis=0)])


def _tcp_matrix(position: FloatArray, quat: FloatArray) -> FloatArray:
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(quat)
    T[:3, 3] = position
    return T


def hand_eye_views(world: World, cameras: Sequence[str], spec: CharucoSpec, board: BoardHandler,
                   poses: Sequence[tuple[FloatArray, FloatArray]],
                   log: Callable[[str], None] | None = None) -> dict[str, list[View]]:
    """Close the gripper on the board, then move the TCP to each pose and look with every camera.
    The TCP pose recorded is the arm's own report (``observe().robot``) once it is still."""
    say = log or (lambda _m: None)
    board.hold_in_gripper()
    here = world.observe([]).robot.hold_action()
    grasp = np.repeat(np.r_[here[:7], 1.0][None], int(round(HOLD_S * world.control_hz)) + 1, axis=0)
    o = world.execute(grasp)
    if o.aborted:
        raise CalibrationError(f"closing the gripper on the board failed: {o.reason}")
    taken: dict[str, list[View]] = {c: [] for c in cameras}
    for i, (pos, quat) in enumerate(poses):
        start = world.observe([]).robot.hold_action()
        o = world.execute(move_plan(start, np.asarray(pos, float), np.asarray(quat, float),
                                    world.control_hz, 1.0))
        if o.aborted:
            say(f"hand-eye pose {i + 1}/{len(poses)} skipped: {o.reason}")
            continue
        obs = world.observe(list(cameras))
        T = _tcp_matrix(obs.robot.tcp_position, obs.robot.tcp_quat)
        for c in cameras:
            img = obs.images[c]
            taken[c].append(View(c, img, detect(img, spec), base_from_tcp=T))
        say(f"hand-eye pose {i + 1}/{len(poses)}: board seen by "
            f"{[c for c in cameras if taken[c][-1].detection is not None]}")
    return taken


def solve_hand_eye(taken: Mapping[str, list[View]], lenses: Mapping[str, tuple[FloatArray, FloatArray]],
                   min_views: int = 5) -> dict[str, CameraResult]:
    out = {}
    for c, views in taken.items():
        K, dist = _lens(lenses, c)
        used = [v for v in views if v.detection is not None]
        _require(views, min_views, "hand-eye")
        he = hand_eye([v.detection for v in used], [v.base_from_tcp for v in used],  # type: ignore[misc]
                      K, dist, min_views=min_views)
        out[c] = _from_extrinsics(c, "hand-eye", views, K, dist, he)
    return out


# --- shared ------------------------------------------------------------------------------------


def _lens(lenses: Mapping[str, tuple[FloatArray, FloatArray]], camera: str) -> tuple[FloatArray, FloatArray]:
    if camera not in lenses:
        raise CalibrationError(f"camera {camera!r} has no intrinsics yet: run `tether calibrate intrinsics "
                               f"--camera {camera}` first (or use the camera's factory intrinsics)")
    K, dist = lenses[camera]
    return np.asarray(K, float), np.asarray(dist, float)


def _from_extrinsics(camera: str, method: str, views: list[View], K: FloatArray, dist: FloatArray,
                     ext: ExtrinsicsResult) -> CameraResult:
    return CameraResult(camera, method, views, K, dist, ext.rms, ext.per_view_rms, ext.world_from_camera,
                        ext.board_in_gripper)


def reprojections(result: CameraResult) -> list[FloatArray | None]:
    """Where the solved calibration puts each detected corner (None for views without a detection)."""
    out: list[FloatArray | None] = []
    poses = iter(result.camera_from_board)
    for v in result.views:
        det = v.detection
        if det is None:
            out.append(None)
        elif result.method == "intrinsics":
            out.append(reproject(det, next(poses), np.eye(4), result.K, result.distortion))
        else:
            assert result.world_from_camera is not None
            if v.world_from_board is not None:
                wb = v.world_from_board
            else:
                assert v.base_from_tcp is not None and result.board_in_gripper is not None
                wb = v.base_from_tcp @ result.board_in_gripper
            out.append(reproject(det, wb, result.world_from_camera, result.K, result.distortion))
    return out


def picture(result: CameraResult, columns: int = 4, tile_width: int = 320) -> NDArray[np.uint8]:
    """Every view: detected corners (green circles) and where the solution puts them (red
    crosses), each labelled with its reprojection error; a banner with the overall error."""
    tiles = []
    rms = iter(result.per_view_rms)
    for i, (v, proj) in enumerate(zip(result.views, reprojections(result), strict=True)):
        if v.detection is not None:
            label = f"{v.camera} {i + 1}: {next(rms):.2f} px, {len(v.detection)} corners"
        else:
            label = f"{v.camera} {i + 1}: board not found"
        img = draw_detection(v.image, v.detection, proj)
        h = int(round(img.shape[0] * tile_width / img.shape[1]))
        tiles.append(draw_detection(cv2.resize(img, (tile_width, h), interpolation=cv2.INTER_AREA), None,
                                    label=label))  # the label at a size one can read
    while len(tiles) % columns:
        tiles.append(np.zeros_like(tiles[0]))
    grid = np.vstack([np.hstack(tiles[r:r + columns]) for r in range(0, len(tiles), columns)])
    banner = np.full((26, grid.shape[1], 3), 30, np.uint8)
    cv2.putText(banner, f"{result.camera} {result.method}: reprojection RMS {result.rms:.3f} px over "
                f"{result.corners} corners in {len(result.used)}/{len(result.views)} views", (6, 18),
                cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([banner, grid])
