"""Min-max normalisation: [-1, 1] on the training range, constant dimensions only centred, saved as JSON."""

import numpy as np
import pytest

from tether.learn.errors import LearnError
from tether.learn.normalize import Normalizer, Stats


def test_range_maps_to_unit_box_and_back(tmp_path):
    x = np.c_[np.linspace(-2, 4, 11), np.full(11, 0.3)]
    n = Normalizer.fit(x)
    y = n.normalize(x)
    np.testing.assert_allclose(y[:, 0].min(), -1) and np.testing.assert_allclose(y[:, 0].max(), 1)
    np.testing.assert_allclose(y[:, 1], 0.0)  # constant: centred, not blown up
    np.testing.assert_allclose(n.unnormalize(y), x)
    Stats(n, n).save(tmp_path / "stats.json")
    back = Stats.load(tmp_path / "stats.json")
    np.testing.assert_allclose(back.action.normalize(x), y)


def test_errors():
    with pytest.raises(LearnError, match="N > 0"):
        Normalizer.fit(np.zeros((0, 3)))
    with pytest.raises(LearnError, match="NaN"):
        Normalizer.fit(np.array([[np.nan]]))
    with pytest.raises(LearnError, match="missing"):
        Stats.load(__import__("pathlib").Path("/nonexistent/stats.json"))


def test_a_constant_dimension_comes_back_as_its_constant():
    """Top-down actions: a tilt entry that never varied must not return the model's error unscaled."""
    x = np.c_[np.linspace(0.3, 0.8, 7), np.full(7, 1e-5)]
    n = Normalizer.fit(x)
    back = n.unnormalize(np.array([[0.5, 0.7], [-1.0, -1.0]]))
    np.testing.assert_allclose(back[:, 1], 1e-5)
    np.testing.assert_allclose(back[:, 0], [0.675, 0.3])


def test_min_span_widens_a_narrow_range_about_its_centre():
    x = np.c_[np.linspace(0.0, 1.0, 5), np.linspace(0.01, 0.02, 5)]
    n = Normalizer.fit(x, min_span=[0.1, 0.2])
    np.testing.assert_allclose(n.low, [0.0, -0.085]) and np.testing.assert_allclose(n.high, [1.0, 0.115])
    assert np.abs(n.normalize(x)[:, 1]).max() <= 0.05 + 1e-12  # a small change reads as small
    np.testing.assert_allclose(n.unnormalize(n.normalize(x)), x)
