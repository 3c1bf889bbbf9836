"""The calibration file every world reads: ``{camera: CameraCalibration.to_dict()}`` as JSON.

It is what ``tether sim snapshot`` writes for the simulated cameras and what ``tether calibrate``
writes for real ones; keys that start with ``_`` are notes (method, errors, date) and are skipped.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from tether.errors import CalibrationError
from tether.geometry import CameraCalibration


def load_calibrations(path: str | Path) -> dict[str, CameraCalibration]:
    p = Path(path)
    if not p.is_file():
        raise CalibrationError(f"calibration file not found: {p} (write it with `tether calibrate`)")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"{p}: not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise CalibrationError(f"{p}: must map camera names to calibrations")
    out = {}
    for cam, d in data.items():
        if cam.startswith("_"):
            continue
        if not isinstance(d, dict):
            raise CalibrationError(f"{p}: {cam}: must be a calibration table")
        try:
            out[cam] = CameraCalibration.from_dict({**d, "name": d.get("name", cam)})
        except CalibrationError as exc:
            raise CalibrationError(f"{p}: {cam}: {exc}") from exc
    return out


def save_calibrations(
    path: str | Path,
    calibrations: Mapping[str, CameraCalibration],
    notes: Mapping[str, Any] | None = None,
    *,
    merge: bool = True,
) -> Path:
    """Write (atomically) the calibrations, keeping other cameras already in the file when ``merge``."""
    p = Path(path)
    data: dict[str, Any] = {}
    if merge and p.is_file():
        try:
            data = json.loads(p.read_text())
        except json.JSONDecodeError:
            data = {}
    for cam, c in calibrations.items():
        data[cam] = c.to_dict()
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
