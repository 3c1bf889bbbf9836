"""The calibration file every world reads: ``{camera: CameraCalibration.to_dict()}`` as JSON.

It is what ``tether sim snapshot`` writes for the simulated cameras and what ``tether calibrate``
writes for real ones. Keys that start with ``_`` are not cameras: ``_intrinsics`` keeps each
camera's lens (K, distortion) from ``tether calibrate intrinsics`` until an extrinsics step makes
it a full calibration, ``_steps`` the log of calibration steps (method, errors, date), and any
other ``_`` key is a note.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tether.errors import CalibrationError
from tether.geometry import CameraCalibration

FloatArray = NDArray[np.float64]
INTRINSICS_KEY = "_intrinsics"
STEPS_KEY = "_steps"


@dataclass(frozen=True)
class Lens:
    """A camera's intrinsics on their own: what an extrinsics step starts from."""

    K: FloatArray
    distortion: FloatArray  # OpenCV (k1, k2, p1, p2, k3); zeros for a pinhole
    width: int
    height: int

    def to_dict(self) -> dict[str, Any]:
        return {"K": np.asarray(self.K).tolist(), "distortion": np.asarray(self.distortion).tolist(),
                "width": int(self.width), "height": int(self.height)}

    @classmethod
    def from_dict(cls, d: Any, where: str) -> Lens:
        try:
            K = np.asarray(d["K"], float)
            dist = np.asarray(d.get("distortion", [0.0] * 5), float).ravel()
            w, h = int(d["width"]), int(d["height"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationError(f"{where}: needs K (3x3), distortion, width and height ({exc})") from exc
        if K.shape != (3, 3) or dist.size not in (4, 5, 8, 12, 14) or w <= 0 or h <= 0:
            raise CalibrationError(f"{where}: K must be 3x3 and distortion 5 numbers, got {K.shape} and "
                                   f"{dist.size}")
        return cls(K, dist, w, h)


def _read(p: Path) -> dict[str, Any]:
    if not p.is_file():
        raise CalibrationError(f"calibration file not found: {p} (write it with `tether calibrate`)")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"{p}: not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise CalibrationError(f"{p}: must map camera names to calibrations")
    return data


def load_calibrations(path: str | Path) -> dict[str, CameraCalibration]:
    p = Path(path)
    out = {}
    for cam, d in _read(p).items():
        if cam.startswith("_"):
            continue
        if not isinstance(d, dict):
            raise CalibrationError(f"{p}: {cam}: must be a calibration table")
        try:
            out[cam] = CameraCalibration.from_dict({**d, "name": d.get("name", cam)})
        except CalibrationError as exc:
            raise CalibrationError(f"{p}: {cam}: {exc}") from exc
    return out


def load_lenses(path: str | Path) -> dict[str, Lens]:
    """Each camera's lens: from ``_intrinsics`` where a step wrote one, else the full entry's K
    (with the distortion ``_intrinsics`` has for it, zeros otherwise). Empty if no file yet."""
    p = Path(path)
    if not p.is_file():
        return {}
    data = _read(p)
    raw = data.get(INTRINSICS_KEY, {})
    if not isinstance(raw, dict):
        raise CalibrationError(f"{p}: {INTRINSICS_KEY} must map cameras to lenses")
    out = {cam: Lens.from_dict(d, f"{p}: {INTRINSICS_KEY}.{cam}") for cam, d in raw.items()}
    for cam, c in load_calibrations(p).items():
        if cam not in out:
            out[cam] = Lens(c.K, np.zeros(5), c.width, c.height)
    return out


def load_distortion(path: str | Path) -> dict[str, FloatArray]:
    """The non-zero lens distortions of the file's cameras (a world undistorts those frames)."""
    return {c: lens.distortion for c, lens in load_lenses(path).items() if np.any(lens.distortion != 0)}


def save_calibrations(
    path: str | Path,
    calibrations: Mapping[str, CameraCalibration],
    notes: Mapping[str, Any] | None = None,
    *,
    lenses: Mapping[str, Lens] | None = None,
    step: Mapping[str, Any] | None = None,
    merge: bool = True,
) -> Path:
    """Write (atomically) the calibrations, lenses and a step's log entry, keeping the other
    cameras, lenses and steps already in the file when ``merge``."""
    p = Path(path)
    data: dict[str, Any] = _read(p) if merge and p.is_file() else {}
    for cam, c in calibrations.items():
        data[cam] = c.to_dict()
    if lenses:
        data.setdefault(INTRINSICS_KEY, {}).update({c: lens.to_dict() for c, lens in lenses.items()})
    if step is not None:
        data.setdefault(STEPS_KEY, []).append(dict(step))
    for k, v in (notes or {}).items():
        data[k if k.startswith("_") else f"_{k}"] = v
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2, default=float)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, p)
    return p
