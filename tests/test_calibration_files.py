"""The calibration file: cameras, lenses and the step log round-trip; bad files are named."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tether.calibration.files import Lens, load_calibrations, load_distortion, load_lenses, save_calibrations
from tether.errors import CalibrationError
from tether.geometry import CameraCalibration

K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])


def test_lenses_then_cameras_round_trip_and_merge(tmp_path):
    p = tmp_path / "calibration.json"
    assert load_lenses(p) == {}
    dist = np.array([0.01, -0.002, 0, 0, 0])
    save_calibrations(p, {}, lenses={"left": Lens(K, dist, 640, 480)}, step={"step": "intrinsics"})
    assert load_calibrations(p) == {} and set(load_lenses(p)) == {"left"}
    T = np.eye(4)
    T[:3, 3] = (0.1, 0.8, 0.7)
    save_calibrations(p, {"left": CameraCalibration("left", K, T, 640, 480)}, step={"step": "known-board"})
    save_calibrations(p, {"right": CameraCalibration("right", K * [[1], [1], [1]], np.eye(4), 640, 480)},
                      notes={"who": "test"})
    c = load_calibrations(p)
    assert set(c) == {"left", "right"} and np.allclose(c["left"].world_from_camera, T)
    lenses = load_lenses(p)
    np.testing.assert_allclose(lenses["left"].distortion, dist)  # kept from the intrinsics step
    assert np.all(lenses["right"].distortion == 0)  # a calibration without a lens step: a pinhole
    assert set(load_distortion(p)) == {"left"}
    data = json.loads(p.read_text())
    assert [s["step"] for s in data["_steps"]] == ["intrinsics", "known-board"] and data["_who"] == "test"
    assert not list(tmp_path.glob(".*tmp"))  # written atomically, nothing left behind


def test_bad_files_are_named(tmp_path):
    with pytest.raises(CalibrationError, match="not found"):
        load_calibrations(tmp_path / "missing.json")
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        load_calibrations(p)
    p.write_text(json.dumps({"left": {"K": [[1, 0], [0, 1]]}}))
    with pytest.raises(CalibrationError, match="left"):
        load_calibrations(p)
    p.write_text(json.dumps({"_intrinsics": {"left": {"K": np.eye(3).tolist(), "width": 640}}}))
    with pytest.raises(CalibrationError, match=r"_intrinsics\.left"):
        load_lenses(p)
