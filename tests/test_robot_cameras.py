"""Camera backends: a RealSense recording (.db3) the test makes with the SDK's software device and
recorder, played back through the real pipeline; OpenCV on a video file; the rig's frame sync."""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from tether.robot.cameras import CameraError, CameraRig, OpenCVCamera, RealSenseCamera
from tether.robot.config import CameraConfig

W, H = 64, 48


def record_realsense(path: Path, serial: str, fx: float, t0_ms: float, n: int = 6) -> None:
    import pyrealsense2 as rs

    dev = rs.software_device()
    dev.register_info(rs.camera_info.serial_number, serial)
    dev.register_info(rs.camera_info.name, "tether software camera")
    sensor = dev.add_sensor("RGB Camera")
    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = W, H, fx, fx + 1, 31.5, 23.5
    intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5
    vs = rs.video_stream()
    vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = (
        rs.stream.color,
        0,
        0,
        W,
        H,
        30,
        3,
        rs.format.rgb8,
    )
    vs.intrinsics = intr
    prof = sensor.add_video_stream(vs)
    rec = rs.recorder(str(path), dev)
    rsensor = rec.query_sensors()[0]
    rsensor.open(prof)
    rsensor.start(lambda f: None)
    for i in range(n):
        f = rs.software_video_frame()
        f.pixels = np.full((H, W, 3), 20 * i, np.uint8)
        f.bpp, f.stride, f.timestamp, f.frame_number = 3, W * 3, t0_ms + i * 1000 / 30, i
        f.domain = rs.timestamp_domain.global_time
        f.profile = prof.as_video_stream_profile()
        sensor.on_video_frame(f)
    time.sleep(0.2)
    rsensor.stop()
    rsensor.close()
    del rec


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("rs")
    record_realsense(d / "left.db3", "111111111111", 50.0, 1000.0)
    record_realsense(d / "right.db3", "222222222222", 60.0, 1000.0 - 1000 / 30)  # one frame earlier
    return d


def _rs(d: Path, name: str, serial: str | None = None) -> RealSenseCamera:
    return RealSenseCamera(
        CameraConfig(name, "realsense", W, H, 30, serial=serial, playback=d / f"{name}.db3")
    )


def test_realsense_playback_gives_factory_intrinsics_frames_and_timestamps(recordings):
    cam = _rs(recordings, "left", "111111111111")
    try:
        K = cam.factory_intrinsics()
        np.testing.assert_allclose(K, [[50, 0, 31.5], [0, 51, 23.5], [0, 0, 1]])
        frames = [cam.read() for _ in range(3)]
        assert [f.image[0, 0, 0] for f in frames] == [0, 20, 40]
        assert np.diff([f.timestamp for f in frames]) == pytest.approx([1 / 30, 1 / 30], abs=1e-4)
        assert cam.describe()["serial"] == "111111111111"
    finally:
        cam.close()
    with pytest.raises(CameraError, match="expected serial 999"):
        _rs(recordings, "left", "999")


def test_a_recording_plays_every_frame_in_order_even_to_a_late_reader(recordings):
    # Regression: switching to non-real-time playback after pipeline.start() let the first frames
    # play in real time and drop, so a reader that came late (a loaded machine) found the short
    # recording over ("no frame within 5000 ms"). The switch now happens before start().
    cam = RealSenseCamera(
        CameraConfig("right", "realsense", W, H, 30, playback=recordings / "right.db3"), timeout_ms=1000
    )
    try:
        time.sleep(0.5)
        frames = [cam.read() for _ in range(6)]
        assert [f.number for f in frames] == [0, 1, 2, 3, 4, 5]
        assert [int(f.image[0, 0, 0]) for f in frames] == [0, 20, 40, 60, 80, 100]
        with pytest.raises(CameraError, match="no frame within 1000 ms"):
            cam.read()  # the recording is over: a clear error, not a hang
    finally:
        cam.close()


def test_a_closed_recording_keeps_its_playback_device_until_exit(recordings):
    # Regression (a CI run aborted): pipeline.stop() dropped the pipeline's last reference to the
    # playback device, whose destructor could free the file reader under a read still queued on the
    # reader thread ("pure virtual method called", abort). The camera now hands the device to a list
    # that lives until exit, so stop() never destroys it; a second close() adds nothing.
    from tether.robot import cameras

    before = len(cameras._CLOSED_PLAYBACK_DEVICES)
    cam = _rs(recordings, "left")
    cam.read()
    cam.close()
    cam.close()
    kept = cameras._CLOSED_PLAYBACK_DEVICES[before:]
    assert len(kept) == 1
    import pyrealsense2 as rs

    assert kept[0].get_info(rs.camera_info.serial_number) == "111111111111"  # still a live device


def test_rig_synchronises_two_cameras_by_timestamp(recordings):
    from dataclasses import replace

    from tether.geometry import CameraCalibration

    rig = CameraRig(
        [_rs(recordings, "left"), _rs(recordings, "right")],
        tolerance=0.005,
        intrinsics={"left": "factory", "right": "factory"},
    )
    try:
        cap = rig.capture()
        assert cap.skew < 0.005
        assert cap.images["left"][0, 0, 0] == 0 and cap.images["right"][0, 0, 0] == 20  # right skipped one
        calib = CameraCalibration("left", np.eye(3) * 400 + np.diag([0, 0, -399]), np.eye(4), W, H)
        merged = rig.merge_calibrations({"left": calib, "right": replace(calib, name="right")})
        assert merged["left"].K[0, 0] == 50 and merged["right"].K[0, 0] == 60
    finally:
        rig.close()


def test_opencv_file_source_reads_rgb_frames_and_loops(tmp_path):
    frames = np.zeros((4, H, W, 3), np.uint8)
    for i in range(4):
        frames[i, :, :, 0] = 60 * i
    iio.imwrite(tmp_path / "v.mp4", frames, fps=10, codec="libx264", macro_block_size=1)
    cam = OpenCVCamera(
        CameraConfig("c", "opencv", W, H, 10, source=str(tmp_path / "v.mp4"), intrinsics="calibration")
    )
    try:
        got = [cam.read() for _ in range(6)]
        reds = [int(f.image[..., 0].mean()) for f in got]
        assert abs(reds[1] - 60) < 8 and abs(reds[4] - reds[0]) < 8  # RGB order; starts over at the end
        ts = [f.timestamp for f in got]
        assert all(b > a for a, b in itertools.pairwise(ts))
        assert cam.factory_intrinsics() is None
    finally:
        cam.close()
    with pytest.raises(CameraError, match="not found"):
        OpenCVCamera(CameraConfig("c", "opencv", W, H, source=str(tmp_path / "missing.mp4")))
    bad = CameraConfig("c", "opencv", W * 2, H, source=str(tmp_path / "v.mp4"))
    with pytest.raises(CameraError, match="the cell file says"):
        OpenCVCamera(bad).read()


def test_rig_undistorts_frames_of_a_camera_with_lens_distortion(tmp_path):
    frames = np.zeros((2, H, W, 3), np.uint8)
    frames[:, ::8] = 255  # horizontal lines: a lens bends them
    iio.imwrite(tmp_path / "v.mp4", frames, fps=10, codec="libx264", macro_block_size=1)
    K = np.array([[40.0, 0, 31.5], [0, 40.0, 23.5], [0, 0, 1]])

    def rig(dist):
        cam = OpenCVCamera(CameraConfig("c", "opencv", W, H, 10, source=str(tmp_path / "v.mp4"),
                                        intrinsics="calibration"))
        r = CameraRig([cam])
        if dist is not None:
            r.undistort("c", K, np.asarray(dist, float))
        return r

    plain, flat, bent = rig(None), rig([0.0] * 5), rig([-0.3, 0.1, 0, 0, 0])
    try:
        a, b, c = (r.capture().images["c"].astype(int) for r in (plain, flat, bent))
        assert np.abs(a - b).mean() < 2.0  # no distortion: the same picture
        assert np.abs(a - c).mean() > 5.0 and a.shape == c.shape  # remapped to the pinhole
    finally:
        for r in (plain, flat, bent):
            r.close()
