"""tether.data.codec: H.264 round trips within tolerance, seeks land on the asked frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from data_helpers import FPS, FRAME_TOLERANCE, make_frames
from tether.data.codec import decode_video, encode_videos
from tether.errors import DatasetError


def test_encode_decode_and_seek(tmp_path: Path) -> None:
    a, b = make_frames(1, 25, 48, 64), make_frames(2, 25, 32, 40)
    pa, pb = tmp_path / "a.mp4", tmp_path / "b.mp4"
    encode_videos({pa: a, pb: b}, FPS)
    full = decode_video(pa, 25, 0.0, FPS, (48, 64))
    assert full.shape == a.shape and full.dtype == np.uint8
    assert np.abs(full.astype(int) - a).mean() < FRAME_TOLERANCE
    assert np.abs(decode_video(pb, 25, 0.0, FPS, (32, 40)).astype(int) - b).mean() < FRAME_TOLERANCE
    # a seek past keyframes (gop 10) decodes exactly the frames a full decode gives
    np.testing.assert_array_equal(decode_video(pa, 3, 13 / FPS, FPS, (48, 64)), full[13:16])
    with pytest.raises(DatasetError, match="expected 5"):
        decode_video(pa, 5, 22 / FPS, FPS, (48, 64))
    with pytest.raises(DatasetError, match="expected"):
        decode_video(pa, 1, 0.0, FPS, (32, 40))  # wrong size
