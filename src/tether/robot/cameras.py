"""Camera backends for a real cell and a rig that captures them together.

``RealSenseCamera`` opens an Intel RealSense by serial (or plays back a ``.db3`` recording made with
the SDK's recorder) and reads its factory colour intrinsics; ``OpenCVCamera`` wraps any
``cv2.VideoCapture`` source (a V4L2 device, a video file, a stream URL), whose intrinsics come from
the calibration file. ``CameraRig`` reads one frame per camera and, when their timestamps are
further apart than the cell's tolerance, keeps reading from the camera that lags until they agree,
so the two views of an observation show the same instant.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from tether.errors import TetherError
from tether.geometry import CameraCalibration
from tether.robot.config import CameraConfig, CellConfig

# Playback devices of closed recordings, kept until the process exits. librealsense destroys a
# playback device inside pipeline.stop() when the pipeline held its last reference, and its
# destructor can free the file reader while the reader thread is still running a queued read: a
# pure virtual call, then abort() (it took down a CI run; under load it happens within a few hundred
# open/close cycles). Holding a reference moves the destruction to exit, long after the thread idles.
_CLOSED_PLAYBACK_DEVICES: list[Any] = []

FloatArray = NDArray[np.float64]


class CameraError(TetherError):
    """A camera could not be opened or stopped delivering frames."""


@dataclass(frozen=True)
class Frame:
    image: NDArray[np.uint8]  # (H, W, 3) RGB
    timestamp: float  # s, in the camera's timestamp domain
    number: int


class Camera(Protocol):
    name: str
    width: int
    height: int

    def read(self) -> Frame: ...

    def latest(self) -> Frame:
        """The newest frame available (older queued frames dropped)."""
        ...

    def factory_intrinsics(self) -> FloatArray | None: ...

    def describe(self) -> dict[str, Any]: ...

    def close(self) -> None: ...


def _check_size(cam: str, img: NDArray[np.uint8], width: int, height: int) -> None:
    if img.shape[:2] != (height, width):
        raise CameraError(
            f"camera {cam!r}: frames are {img.shape[1]}x{img.shape[0]}, the cell file says {width}x{height}"
        )


class RealSenseCamera:
    """An Intel RealSense colour stream, from a device (by serial) or a ``.db3`` recording."""

    def __init__(self, cfg: CameraConfig, *, timeout_ms: int = 5000) -> None:
        import pyrealsense2 as rs

        self._rs = rs
        self.name, self.width, self.height = cfg.name, cfg.width, cfg.height
        self._timeout = timeout_ms
        self._pipeline = rs.pipeline()
        self._device: Any = None  # the playback device, kept past close() (_CLOSED_PLAYBACK_DEVICES)
        config = rs.config()
        self.playback = cfg.playback
        if cfg.playback is not None:
            if not Path(cfg.playback).is_file():
                raise CameraError(f"camera {cfg.name!r}: recording not found: {cfg.playback}")
            config.enable_device_from_file(str(cfg.playback), repeat_playback=False)
        else:
            config.enable_device(str(cfg.serial))
        config.enable_stream(rs.stream.color, cfg.width, cfg.height, rs.format.rgb8, cfg.fps)
        try:
            # Resolve first, then start: pipeline.start() reuses the config's resolved profile (its
            # device), so a recording is switched to non-real-time playback before its reader
            # thread dispatches a frame. Switched after start(), the first frames are played in
            # real time and dropped by the pipeline's one-frame queue, and a short recording may
            # reach its end before the first read (the flaky "no frame within 5000 ms").
            device = config.resolve(rs.pipeline_wrapper(self._pipeline)).get_device()
            if cfg.playback is not None:
                device.as_playback().set_real_time(False)  # every frame, in order
            else:
                sensor = device.first_color_sensor()
                if sensor.supports(rs.option.global_time_enabled):
                    sensor.set_option(rs.option.global_time_enabled, 1)  # host-aligned stamps for syncing
            profile = self._pipeline.start(config)
        except RuntimeError as exc:
            what = f"recording {cfg.playback}" if cfg.playback else f"serial {cfg.serial}"
            raise CameraError(
                f"camera {cfg.name!r}: cannot open RealSense {what} at {cfg.width}x{cfg.height} "
                f"{cfg.fps} fps: {exc}"
            ) from exc
        device = profile.get_device()
        self._device = device
        self.serial = device.get_info(rs.camera_info.serial_number)
        if cfg.serial is not None and self.serial != cfg.serial:
            self.close()
            raise CameraError(
                f"camera {cfg.name!r}: expected serial {cfg.serial}, the device is {self.serial}"
            )
        self.model = device.get_info(rs.camera_info.name)
        self._intr = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()

    def factory_intrinsics(self) -> FloatArray:
        i = self._intr
        return np.array([[i.fx, 0.0, i.ppx], [0.0, i.fy, i.ppy], [0.0, 0.0, 1.0]])

    def distortion(self) -> tuple[str, list[float]]:
        return str(self._intr.model), [float(c) for c in self._intr.coeffs]

    def _frame(self, frames: Any) -> Frame:
        color = frames.get_color_frame()
        img = np.asanyarray(color.get_data()).copy()
        _check_size(self.name, img, self.width, self.height)
        return Frame(img, float(color.get_timestamp()) / 1000.0, int(color.get_frame_number()))

    def read(self) -> Frame:
        try:
            return self._frame(self._pipeline.wait_for_frames(self._timeout))
        except RuntimeError as exc:
            raise CameraError(f"camera {self.name!r}: no frame within {self._timeout} ms ({exc})") from exc

    def latest(self) -> Frame:
        if self.playback is not None:
            return self.read()  # a recording is read in order; nothing is stale
        frame = self.read()
        while (more := self._pipeline.poll_for_frames()) and more.size():
            frame = self._frame(more)
        return frame

    def describe(self) -> dict[str, Any]:
        model, coeffs = self.distortion()
        return {
            "driver": "realsense",
            "serial": self.serial,
            "model": self.model,
            "playback": str(self.playback) if self.playback else None,
            "resolution": f"{self.width}x{self.height}",
            "factory_K": self.factory_intrinsics().tolist(),
            "distortion": {"model": model, "coeffs": coeffs},
        }

    def close(self) -> None:
        if self.playback is not None and self._device is not None:
            _CLOSED_PLAYBACK_DEVICES.append(self._device)  # see _CLOSED_PLAYBACK_DEVICES
        self._device = None
        with contextlib.suppress(RuntimeError):
            self._pipeline.stop()


class OpenCVCamera:
    """Any ``cv2.VideoCapture`` source; a file source starts over at its end (dry runs, tests)."""

    def __init__(self, cfg: CameraConfig) -> None:
        import cv2

        self._cv2 = cv2
        self.name, self.width, self.height = cfg.name, cfg.width, cfg.height
        self.source = cfg.source
        self._is_file = isinstance(cfg.source, str) and Path(cfg.source).is_file()
        if (
            isinstance(cfg.source, str)
            and "://" not in cfg.source
            and not cfg.source.startswith("/dev/")
            and not self._is_file
        ):
            raise CameraError(f"camera {cfg.name!r}: video file not found: {cfg.source}")
        self._cap = cv2.VideoCapture(cfg.source)
        if not self._cap.isOpened():
            raise CameraError(f"camera {cfg.name!r}: OpenCV cannot open source {cfg.source!r}")
        if not self._is_file:
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, cfg.width)
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, cfg.height)
            self._cap.set(cv2.CAP_PROP_FPS, cfg.fps)
        self._fps = float(self._cap.get(cv2.CAP_PROP_FPS) or cfg.fps) or float(cfg.fps)
        self._count = 0
        self._loops = 0
        self._duration = 0.0

    def factory_intrinsics(self) -> None:
        return None

    def read(self) -> Frame:
        cv2 = self._cv2
        ok, bgr = self._cap.read()
        if not ok and self._is_file:
            self._duration = self._count / self._fps
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            self._loops += 1
            ok, bgr = self._cap.read()
        if not ok or bgr is None:
            raise CameraError(f"camera {self.name!r}: source {self.source!r} delivered no frame")
        img = np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        _check_size(self.name, img, self.width, self.height)
        if self._is_file:  # the file's own clock, continued across loops
            ts = self._loops * self._duration + float(self._cap.get(cv2.CAP_PROP_POS_MSEC)) / 1000.0
        else:
            ts = time.monotonic()
        frame = Frame(img, ts, self._count)
        self._count += 1
        return frame

    def latest(self) -> Frame:
        if self._is_file:
            return self.read()
        for _ in range(4):  # V4L2 keeps a few buffers; grab past them to the newest
            self._cap.grab()
        return self.read()

    def describe(self) -> dict[str, Any]:
        return {
            "driver": "opencv",
            "source": self.source,
            "resolution": f"{self.width}x{self.height}",
            "backend": self._cap.getBackendName(),
        }

    def close(self) -> None:
        self._cap.release()


def open_camera(cfg: CameraConfig) -> Camera:
    if cfg.driver == "realsense":
        return RealSenseCamera(cfg)
    if cfg.driver == "opencv":
        return OpenCVCamera(cfg)
    raise CameraError(f"camera {cfg.name!r}: unknown driver {cfg.driver!r}")


@dataclass(frozen=True)
class Capture:
    images: Mapping[str, NDArray[np.uint8]]
    timestamps: Mapping[str, float]

    @property
    def skew(self) -> float:
        """Largest time difference between two of the frames (s)."""
        t = list(self.timestamps.values())
        return max(t) - min(t) if t else 0.0


class CameraRig:
    """Several cameras read together, frames matched by timestamp within ``tolerance`` seconds."""

    def __init__(
        self,
        cameras: Sequence[Camera],
        tolerance: float = 0.02,
        intrinsics: Mapping[str, str] | None = None,
        max_reads: int = 8,
    ) -> None:
        self._cams = {c.name: c for c in cameras}
        self.tolerance = tolerance
        self.max_reads = max_reads
        self._intrinsics = dict(intrinsics or {})
        self._maps: dict[str, tuple[NDArray[np.float32], NDArray[np.float32]]] = {}

    @classmethod
    def from_cell(cls, cell: CellConfig, names: Sequence[str] | None = None) -> CameraRig:
        opened: list[Camera] = []
        try:
            for name in names or list(cell.cameras):
                opened.append(open_camera(cell.cameras[name]))
        except Exception:
            for c in opened:
                c.close()
            raise
        return cls(opened, cell.sync_tolerance, {n: c.intrinsics for n, c in cell.cameras.items()})

    @property
    def names(self) -> list[str]:
        return list(self._cams)

    def undistort(self, name: str, K: FloatArray, distortion: FloatArray) -> None:
        """Deliver ``name``'s frames undistorted (remapped to the pinhole ``K``)."""
        import cv2

        cam = self.camera(name)
        self._maps[name] = cv2.initUndistortRectifyMap(
            np.asarray(K, float), np.asarray(distortion, float), None, np.asarray(K, float),
            (cam.width, cam.height), cv2.CV_32FC1)

    def _image(self, name: str, img: NDArray[np.uint8]) -> NDArray[np.uint8]:
        if name not in self._maps:
            return img
        import cv2

        mx, my = self._maps[name]
        return cv2.remap(img, mx, my, cv2.INTER_LINEAR)

    def camera(self, name: str) -> Camera:
        if name not in self._cams:
            raise CameraError(f"unknown camera {name!r}; the rig has {', '.join(self._cams)}")
        return self._cams[name]

    def capture(self, names: Sequence[str] | None = None) -> Capture:
        """One frame per camera, all within the tolerance of each other (or a :class:`CameraError`)."""
        names = list(names or self._cams)
        frames = {n: self.camera(n).latest() for n in names}
        for _ in range(self.max_reads * len(names)):
            ts = {n: f.timestamp for n, f in frames.items()}
            if max(ts.values()) - min(ts.values()) <= self.tolerance:
                break
            behind = min(ts, key=ts.__getitem__)
            frames[behind] = self.camera(behind).read()
        else:
            ts = {n: f.timestamp for n, f in frames.items()}
            raise CameraError(
                f"cameras {', '.join(names)} did not deliver frames within {self.tolerance * 1000:.0f} "
                f"ms of each other (timestamps {', '.join(f'{n}={t:.3f}' for n, t in ts.items())} s); "
                "are their clocks in one domain (global time) and their frame rates equal?"
            )
        return Capture({n: self._image(n, f.image) for n, f in frames.items()},
                       {n: f.timestamp for n, f in frames.items()})

    def merge_calibrations(
        self, calibrations: Mapping[str, CameraCalibration]
    ) -> dict[str, CameraCalibration]:
        """The file's calibrations, with the factory K for cameras that ask for it."""
        out = dict(calibrations)
        for name, cam in self._cams.items():
            if self._intrinsics.get(name) == "factory" and name in out:
                K = cam.factory_intrinsics()
                if K is not None:
                    out[name] = replace(out[name], K=K)
        return out

    def close(self) -> None:
        for c in self._cams.values():
            c.close()
        self._cams.clear()
