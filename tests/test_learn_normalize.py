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
