"""Camera frames as H.264 video: encoding an episode's cameras, decoding a span of frames.

Frames are stored lossy (crf 17, yuv420p), so frames read back differ slightly from those
written: a mean absolute error of about 1 in 0..255 on smooth renders, more on fine colour
detail (4:2:0 chroma) and on camera read noise, which the encoder smooths. Measured on a play
episode of the noisy default scene (161 frames, two 640x480 cameras and the 320x240 wrist):
preset ultrafast at crf 17 takes 2.2 CPU-s of ffmpeg, 10.8 MB, a mean error of 2.0 levels
against the noisy frames; veryfast at crf 13 took 8.1 CPU-s, 13.7 MB, 1.9 levels. Encoding is a
third of a play attempt's CPU, so the faster preset wins.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import imageio_ffmpeg
import numpy as np
from numpy.typing import NDArray

from tether.errors import DatasetError

# Near-transparent quality, keyframe every 10 frames so LeRobot's random access decodes at most
# 9 extra frames. Accurate swscale rounding/chroma roughly halves the colour error of the
# RGB <-> yuv420p conversion.
VIDEO_CODEC = "libx264"
VIDEO_CODEC_NAME = "h264"  # what info.json's video.codec says
VIDEO_PIX_FMT = "yuv420p"
VIDEO_CRF = 17
VIDEO_GOP = 10
VIDEO_PRESET = "ultrafast"  # see the module docstring
_SWS_FLAGS = ["-sws_flags", "accurate_rnd+full_chroma_int"]
# imageio-ffmpeg waits a fixed 10 s (wall) for ffmpeg's stream header, then kills it and says "Could not
# load meta information", as it does for a broken file. On a starved machine (training at nice 19 beside
# play on 2 cores) a sound file can take longer than that, so a failure after most of that wait is tried
# again; one that comes quickly is the file's fault.
_HEADER_WAIT_S = 10.0
_HEADER_TRIES = 3
_log = logging.getLogger(__name__)


def encode_videos(jobs: dict[Path, NDArray[np.uint8]], fps: int) -> None:
    """Encode each (T, H, W, 3) array to its path; one ffmpeg per video, all fed in lockstep."""
    writers = {}
    try:
        for path, frames in jobs.items():
            _, h, w, _ = frames.shape
            writers[path] = imageio_ffmpeg.write_frames(
                str(path),
                (w, h),
                fps=fps,
                codec=VIDEO_CODEC,
                pix_fmt_in="rgb24",
                pix_fmt_out=VIDEO_PIX_FMT,
                quality=None,
                macro_block_size=2,
                ffmpeg_log_level="error",
                output_params=[
                    *_SWS_FLAGS,
                    *("-crf", str(VIDEO_CRF), "-g", str(VIDEO_GOP), "-preset", VIDEO_PRESET),
                    *("-f", "mp4"),  # the temporary name has no .mp4 suffix
                ],
            )
            writers[path].send(None)
        for t in range(max((len(f) for f in jobs.values()), default=0)):
            for path, frames in jobs.items():
                writers[path].send(np.ascontiguousarray(frames[t]))
    except OSError as exc:
        raise DatasetError(f"video encoding failed: {exc}") from exc
    finally:
        for writer in writers.values():
            writer.close()  # waits for ffmpeg to finish the file
    for path in jobs:
        if not path.is_file() or path.stat().st_size == 0:
            raise DatasetError(f"ffmpeg did not write {path}")


def decode_video(
    path: Path, count: int, start_s: float, fps: int, size: tuple[int, int]
) -> NDArray[np.uint8]:
    """``count`` frames starting at time ``start_s``; exact as long as pts are k / fps."""
    attempt = 0
    while True:
        attempt += 1
        t0 = time.monotonic()
        try:
            return _decode_once(path, count, start_s, fps, size)
        except _NoHeaderError as exc:
            slow = time.monotonic() - t0 >= 0.9 * _HEADER_WAIT_S
            if slow and attempt < _HEADER_TRIES:
                _log.warning("ffmpeg gave no header for %s within %.0f s; trying again", path, _HEADER_WAIT_S)
                continue
            why = (
                f"ffmpeg gave no stream header within {_HEADER_WAIT_S:.0f} s, {attempt} times "
                "(is the machine starved of CPU?)"
                if slow
                else str(exc.__cause__) or f"ffmpeg gave no frames ({type(exc.__cause__).__name__})"
            )
            raise DatasetError(f"cannot decode video {path}: {why}") from exc.__cause__


class _NoHeaderError(Exception):
    """ffmpeg died or was killed before it described the stream."""


def _decode_once(
    path: Path, count: int, start_s: float, fps: int, size: tuple[int, int]
) -> NDArray[np.uint8]:
    h, w = size
    input_params = []
    seek = start_s - 0.5 / fps  # half a frame early: rounding must not skip the first frame
    if seek > 0:
        input_params = ["-ss", f"{seek:.6f}"]
    reader = imageio_ffmpeg.read_frames(
        str(path),
        input_params=input_params,
        output_params=[*_SWS_FLAGS, "-fps_mode", "passthrough", "-frames:v", str(count)],
    )
    out = np.empty((count, h, w, 3), np.uint8)
    got = 0
    try:
        try:
            meta = next(reader)
        except (OSError, RuntimeError, StopIteration) as exc:
            raise _NoHeaderError() from exc
        if tuple(meta["size"]) != (w, h):
            raise DatasetError(f"video {path} is {meta['size']} (w, h), expected {(w, h)}")
        for raw in reader:
            if got == count:
                break
            out[got] = np.frombuffer(raw, np.uint8).reshape(h, w, 3)
            got += 1
    except (OSError, RuntimeError, StopIteration) as exc:
        raise DatasetError(f"cannot decode video {path}: {exc}") from exc
    finally:
        reader.close()
    if got < count:
        raise DatasetError(f"video {path} has {got} frames from t={start_s:.3f}s, expected {count}")
    return out
