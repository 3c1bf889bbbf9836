import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tether.errors import CalibrationError
from tether.geometry import (
    CameraCalibration,
    intrinsics_from_fovy,
    look_at,
    pixel_rays,
    point_to_ray_distance,
    project,
    triangulate_midpoint,
)

coords = st.floats(-0.5, 0.5, allow_nan=False)


def _cams():
    K = intrinsics_from_fovy(55.0, 640, 480)
    a = CameraCalibration("left", K, look_at([0.45, 1.0, 0.46], [0.6, 0.0, 0.1]), 640, 480)
    b = CameraCalibration("right", K, look_at([0.45, -1.0, 0.46], [0.6, 0.0, 0.1]), 640, 480)
    return a, b


@settings(max_examples=60, deadline=None)
@given(coords, coords, st.floats(0.0, 0.5))
def test_project_then_triangulate_recovers_point(x, y, z):
    a, b = _cams()
    p = np.array([0.6 + x * 0.6, y, z])
    ua, _ = project(a, p)
    ub, _ = project(b, p)
    q, gap = triangulate_midpoint(a, ua, b, ub)
    assert np.linalg.norm(q - p) < 1e-6
    assert gap[0] < 1e-6


@settings(max_examples=60, deadline=None)
@given(st.floats(0, 639), st.floats(0, 479), st.floats(0.2, 3.0))
def test_pixel_ray_projects_back_to_pixel(u, v, depth):
    a, _ = _cams()
    o, d = pixel_rays(a, [u, v])
    uv, z = project(a, o + depth * d)
    assert np.allclose(uv, [u, v], atol=1e-6)
    assert z[0] > 0


def test_gap_measures_ray_separation():
    a, b = _cams()
    p = np.array([0.6, 0.0, 0.1])
    ua, _ = project(a, p)
    ub, _ = project(b, p + np.array([0, 0, 0.05]))
    _, gap = triangulate_midpoint(a, ua, b, ub)
    assert 0.01 < gap[0] < 0.05


def test_point_to_ray_distance():
    d = point_to_ray_distance([[0, 1, 0]], [[0, 0, 0]], [[1, 0, 0]])
    assert d[0] == pytest.approx(1.0)


def test_calibration_round_trip_and_errors():
    a, _ = _cams()
    assert np.allclose(CameraCalibration.from_dict(a.to_dict()).K, a.K)
    with pytest.raises(CalibrationError, match="3x3"):
        CameraCalibration("x", np.eye(2), np.eye(4), 10, 10)
    bad = np.eye(4)
    bad[0, 0] = 2
    with pytest.raises(CalibrationError, match="rigid"):
        CameraCalibration("x", np.eye(3), bad, 10, 10)
    with pytest.raises(CalibrationError, match="NaN"):
        CameraCalibration("x", np.full((3, 3), np.nan), np.eye(4), 10, 10)
    with pytest.raises(CalibrationError, match="missing field 'K'"):
        CameraCalibration.from_dict({"name": "x"})
    with pytest.raises(ValueError, match="NaN"):
        project(a, [np.nan, 0, 0])
