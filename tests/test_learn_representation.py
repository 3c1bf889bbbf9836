"""World actions <-> model vectors: rotations survive the 6-D round trip, whatever the quaternion sign."""

import numpy as np
import pytest

from tether.learn.errors import LearnError
from tether.learn.representation import (
    actions_to_model,
    model_to_actions,
    quat_to_6d,
    sixd_to_quat,
    state_to_proprio,
)
from tether.rotations import angle_between, euler_quat


def test_round_trip_and_sign_invariance():
    rng = np.random.default_rng(0)
    q = np.stack([euler_quat("xyz", rng.uniform(-3, 3, 3)) for _ in range(20)])
    a = np.c_[rng.uniform(0, 1, (20, 3)), q, rng.uniform(0, 1, 20)]
    m = actions_to_model(a)
    assert m.shape == (20, 10)
    flipped = a.copy()
    flipped[:, 3:7] *= -1
    np.testing.assert_allclose(actions_to_model(flipped), m, atol=1e-12)  # q and -q: one target
    back = model_to_actions(m)
    np.testing.assert_allclose(back[:, :3], a[:, :3])
    assert all(angle_between(x, y) < 1e-9 for x, y in zip(back[:, 3:7], q, strict=True))
    np.testing.assert_array_equal(back[:, 7], (a[:, 7] >= 0.5).astype(float))


def test_noisy_6d_is_orthonormalised():
    r6 = quat_to_6d([[1.0, 0, 0, 0]]) + 0.05
    q = sixd_to_quat(r6)
    assert q.shape == (1, 4) and abs(np.linalg.norm(q) - 1) < 1e-9


def test_proprio_layout_and_errors():
    s = np.zeros((3, 15))
    s[:, 7] = 0.04
    s[:, 8:11] = [0.5, 0.1, 0.2]
    s[:, 11] = 1.0
    p = state_to_proprio(s)
    assert p.shape == (3, 10)
    np.testing.assert_allclose(p[0], [0.5, 0.1, 0.2, 1, 0, 0, 0, 1, 0, 0.04])
    with pytest.raises(LearnError, match="15 values"):
        state_to_proprio(np.zeros((2, 14)))
    with pytest.raises(LearnError, match="xyz, wxyz, gripper"):
        actions_to_model(np.zeros((2, 7)))
