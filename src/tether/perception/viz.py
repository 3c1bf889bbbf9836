"""Pictures of what the estimator saw: its masks and its 3-D estimate drawn over both views."""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np
from numpy.typing import NDArray

from tether.geometry import CameraCalibration, project
from tether.perception.estimator import SceneEstimate

COLOURS = {"fruit": (255, 200, 0), "container": (0, 160, 255)}  # RGB


def _box(o_pos: tuple[float, float, float], top: float, r: float) -> NDArray[np.float64]:
    x, y, z = o_pos
    corners = ((-r, -r), (r, -r), (r, r), (-r, r))
    return np.array([[x + dx, y + dy, zz] for zz in (z, top) for dx, dy in corners])


EDGES = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]


def draw_estimate(images: Mapping[str, NDArray[np.uint8]], calibrations: Mapping[str, CameraCalibration],
                  estimate: SceneEstimate, masks: Mapping[str, Mapping[str, NDArray[np.bool_]]] | None = None,
                  truth: Mapping[str, str] | None = None) -> NDArray[np.uint8]:
    """Both views side by side: role masks tinted, each object's box and its label (and, when
    given, the true locations for comparison)."""
    panels = []
    for cam, img in images.items():
        out = img.astype(np.float32)
        for role, per_cam in (masks or {}).items():
            m = per_cam.get(cam)
            if m is not None:
                out[m] = 0.45 * out[m] + 0.55 * np.array(COLOURS.get(role, (255, 0, 255)), np.float32)
        canvas = np.ascontiguousarray(out.clip(0, 255).astype(np.uint8))
        cal = calibrations[cam]
        for role, o in estimate.objects.items():
            col = COLOURS.get(role, (255, 0, 255))
            if o.position is None or o.top is None or o.radius is None:
                continue
            uv, depth = project(cal, _box(o.position, o.top, o.radius))
            if np.any(depth <= 0):
                continue
            p = np.round(uv).astype(int)
            for a, b in EDGES:
                cv2.line(canvas, tuple(p[a]), tuple(p[b]), col, 1, cv2.LINE_AA)
            flag = "" if o.upright in (None, True) else " (lying)" if role == "fruit" else " (tipped)"
            label = f"{role}: {o.location}{flag}"
            if truth is not None:
                label += f" [truth {truth.get(role, '?')}]"
            org = (int(p[:, 0].min()), max(int(p[:, 1].min()) - 4, 12))
            cv2.putText(canvas, label, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(canvas, label, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45, col, 1, cv2.LINE_AA)
        panels.append(canvas)
    h = max(p.shape[0] for p in panels)
    return np.hstack([np.pad(p, ((0, h - p.shape[0]), (0, 0), (0, 0))) for p in panels])
