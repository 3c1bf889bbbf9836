"""Change detection between two frames of one static camera, under a real camera's noise."""

import numpy as np
import pytest

from tether.change import ChangeConfig, changed, gain


def _scene(seed: int = 0) -> np.ndarray:
    """A smooth, textured background like a table seen by a camera."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:240, 0:320].astype(float)
    base = 110 + 40 * np.sin(xx / 17.0) * np.cos(yy / 23.0)
    tex = rng.normal(0, 12, (240 // 4, 320 // 4))
    tex = np.kron(tex, np.ones((4, 4)))
    img = np.stack([base + tex, base * 0.9 + tex, base * 0.7 + tex], axis=-1)
    return np.clip(img, 0, 255).astype(np.uint8)


def _camera(img: np.ndarray, rng: np.random.Generator, read: float = 2.0, g: float = 1.0) -> np.ndarray:
    return np.clip(img.astype(float) * g + rng.normal(0, read, img.shape), 0, 255).astype(np.uint8)


def test_identical_frames_change_nowhere_and_sizes_must_match():
    a = _scene()
    assert not changed(a, a).any()
    with pytest.raises(ValueError, match="differ in size"):
        changed(a, a[:100])


def test_noise_exposure_and_light_drift_are_not_changes():
    rng = np.random.default_rng(1)
    a = _scene()
    for g in (0.93, 1.0, 1.06):  # exposure/lighting a few percent off, plus read noise
        m = changed(_camera(a, rng), _camera(a, rng, g=g))
        assert m.mean() < 1e-3
    # the fitted gain is the exposure change
    f = a.astype(np.float32)
    assert np.allclose(gain(f, 1.05 * f), 1.05, atol=0.01)


def test_an_object_is_a_change_and_a_speck_is_not():
    rng = np.random.default_rng(2)
    a = _scene()
    b = a.copy()
    b[100:130, 150:190] = (30, 160, 40)  # an object
    b[20, 20] = 255 - b[20, 20]  # one bad pixel
    m = changed(_camera(a, rng), _camera(b, rng, g=1.04))
    assert m[110:120, 160:180].all()
    assert not m[15:25, 15:25].any()
    assert m.mean() < 0.03


def test_the_floor_keeps_faint_differences_out():
    a = _scene()
    b = a.astype(int)
    b[50:80, 50:80] += 6  # fainter than the floor
    m = changed(a, np.clip(b, 0, 255).astype(np.uint8), ChangeConfig(floor=10.0))
    assert not m.any()


def test_smoothed_once_gives_the_same_residual_and_mask():
    """A caller comparing one image with many smooths it once; the answer is the same, and equals
    the plain per-pixel max over channels."""
    from tether.change import changed_smoothed, residual, residual_smoothed, smooth

    rng = np.random.default_rng(4)
    a = _camera(_scene(), rng)
    b = _camera(_scene(), rng, g=1.03)
    b[60:120, 100:180] = 30  # something moved
    cfg = ChangeConfig()
    fa, fb = smooth(a, cfg), smooth(b, cfg)
    r, thr = residual(a, b, cfg)
    r2, thr2 = residual_smoothed(fa, fb, cfg)
    np.testing.assert_array_equal(r, r2)
    assert thr == thr2
    np.testing.assert_array_equal(r, np.abs(fb - gain(fa, fb, cfg.sample_step) * fa).max(axis=-1))
    np.testing.assert_array_equal(changed(a, b, cfg), changed_smoothed(fa, fb, cfg))
    assert changed(a, b, cfg)[90, 140]
    with pytest.raises(ValueError, match="differ in size"):
        residual_smoothed(fa, fb[:100], cfg)


@pytest.mark.parametrize("radius", [1, 4, 16, 30])
def test_dilate_ellipse_is_opencvs_ellipse_dilation(radius):
    import cv2

    from tether.change import dilate_ellipse

    rng = np.random.default_rng(radius)
    for h, w in [(48, 64), (7, 90), (90, 5)]:
        mask = (rng.random((h, w)) > 0.97).astype(np.uint8)
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
        assert np.array_equal(dilate_ellipse(mask, radius), cv2.dilate(mask, kernel))
    with pytest.raises(ValueError, match="2-D uint8"):
        dilate_ellipse(np.zeros((4, 4), bool), 2)
