"""tether.sim.frames: a pooled array is never handed out while an episode still holds it."""

from __future__ import annotations

import numpy as np

from tether.sim.frames import FramePool


def _address(a: np.ndarray) -> int:
    return int(a.__array_interface__["data"][0])


def test_reuses_only_arrays_nobody_holds() -> None:
    pool = FramePool(keep=2)
    a = pool.take(10, 4, 6)
    assert a.shape == (10, 4, 6, 3) and a.dtype == np.uint8
    b = pool.take(10, 4, 6)
    assert not np.shares_memory(a, b)  # a is still held
    a_ptr = _address(a)
    del a
    c = pool.take(12, 4, 6)  # a's memory is free again (capacity 64 covers 12 frames)
    assert _address(c) == a_ptr
    assert not np.shares_memory(c, b)


def test_grows_a_free_array_and_keeps_at_most_keep() -> None:
    pool = FramePool(keep=1)
    a = pool.take(5, 2, 2)
    held = [pool.take(5, 2, 2) for _ in range(3)]  # pool full and busy: fresh arrays
    assert all(not np.shares_memory(a, h) for h in held)
    del a
    big = pool.take(100, 2, 2)  # longer than the free array: replaced by a bigger one
    assert big.shape[0] == 100 and big.base.shape[0] == 128
    del big
    assert pool.take(70, 2, 2).base.shape[0] == 128
    other = pool.take(5, 3, 2)  # other sizes have their own arrays
    assert other.shape == (5, 3, 2, 3)
