"""tether.data.codec: H.264 round trips within tolerance, seeks land on the asked frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from data_helpers import FPS, FRAME_TOLERANCE, make_frames
from tether.data import codec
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


class _Clock:
    """time.monotonic for codec: each read moves on by the next of ``steps`` seconds."""

    def __init__(self, steps: list[float]) -> None:
        self.now, self.steps = 0.0, steps

    def __call__(self) -> float:
        self.now += self.steps.pop(0) if self.steps else 0.0
        return self.now


def _no_header_then_real(monkeypatch: pytest.MonkeyPatch, failures: int) -> list[int]:
    """imageio_ffmpeg.read_frames that fails like its 10 s header wait ``failures`` times, then works."""
    real, calls = codec.imageio_ffmpeg.read_frames, []

    def read_frames(*args, **kwargs):
        calls.append(1)
        if len(calls) <= failures:
            def gen():
                raise OSError("Could not load meta information\n=== stderr ===\n")
                yield  # a generator, like the real one

            return gen()
        return real(*args, **kwargs)

    monkeypatch.setattr(codec.imageio_ffmpeg, "read_frames", read_frames)
    return calls


def test_decode_retries_a_header_wait_cut_by_load(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    a = make_frames(1, 5, 32, 40)
    encode_videos({tmp_path / "a.mp4": a}, FPS)
    calls = _no_header_then_real(monkeypatch, failures=2)
    # each try reads the clock twice; the failed ones took 10 s (imageio-ffmpeg's wait), the last one 0
    monkeypatch.setattr(codec.time, "monotonic", _Clock([0.0, 10.0, 0.0, 10.0, 0.0, 0.0]))
    out = decode_video(tmp_path / "a.mp4", 5, 0.0, FPS, (32, 40))
    assert len(calls) == 3 and np.abs(out.astype(int) - a).mean() < FRAME_TOLERANCE
    calls = _no_header_then_real(monkeypatch, failures=5)
    monkeypatch.setattr(codec.time, "monotonic", _Clock([0.0, 10.0] * 3))
    with pytest.raises(DatasetError, match="no stream header within 10 s, 3 times"):
        decode_video(tmp_path / "a.mp4", 5, 0.0, FPS, (32, 40))
    assert len(calls) == 3


def test_decode_does_not_retry_a_quick_failure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = _no_header_then_real(monkeypatch, failures=1)
    monkeypatch.setattr(codec.time, "monotonic", _Clock([0.0, 0.2]))
    with pytest.raises(DatasetError, match="Could not load meta information"):
        decode_video(tmp_path / "none.mp4", 5, 0.0, FPS, (32, 40))
    assert len(calls) == 1
    (tmp_path / "junk.mp4").write_bytes(b"not a video")  # and a real broken file fails at once
    with pytest.raises(DatasetError, match="cannot decode video"):
        decode_video(tmp_path / "junk.mp4", 5, 0.0, FPS, (32, 40))
