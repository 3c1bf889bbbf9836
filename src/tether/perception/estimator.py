"""Scene-state estimation from the two calibrated static views: where each object is, and how.

For each object role (fruit, container) of the task library: its masks in both views (changed
against the empty cell, labelled by the role's colours), their visual hull, and from the hull's
largest blob the object's position, its top, the surface under it and so its location (table,
shelf, in the container), whether it stands or lies, whether it is on the table at all and in
reach. Everything it needs was learned at set-up from the empty cell and the demos
(:meth:`SceneEstimator.learn`); nothing comes from a simulator.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tether.errors import TetherError
from tether.perception.cell import CellSetup
from tether.perception.hull import Blob, VoxelGrid
from tether.perception.masks import RoleColours, ShadeGate, disc_pixels, foreground, silhouette
from tether.summary import DemoSummary
from tether.tasks import IN_CONTAINER, TaskSpec
from tether.world import Observation

ROLES = ("fruit", "container")


@dataclass(frozen=True)
class ObjectEstimate:
    role: str
    visible: bool  # seen in both views
    pixels: dict[str, int]  # role pixels per camera
    position: tuple[float, float, float] | None  # hull centroid (x, y) and the supporting height
    top: float | None  # top of the object (m)
    height: float | None  # top above what it stands on (m)
    radius: float | None  # half its horizontal extent (m)
    location: str  # table | shelf | bowl (in the container) | fallen | unknown
    upright: bool | None
    on_table: bool  # on the table's top (or on something on it), not off it
    in_reach: bool


@dataclass(frozen=True)
class SceneEstimate:
    frame_id: str
    objects: dict[str, ObjectEstimate]

    @property
    def locations(self) -> dict[str, str]:
        return {r: o.location for r, o in self.objects.items()}

    def positions(self) -> dict[str, NDArray[np.float64]]:
        return {r: np.asarray(o.position) for r, o in self.objects.items() if o.position is not None}


@dataclass(frozen=True)
class RoleShape:
    """What an upright object of a role looks like (learned from the demos' first views)."""

    height: float  # top above its surface when standing, as the hull has it (m)
    radius: float  # half its horizontal extent, as the hull has it (m)
    aspect: float  # its silhouette's height over width (the smaller of the two views)
    flare: float  # its silhouette's top-third width over its bottom-third width (the larger)

    @property
    def tall(self) -> bool:
        """Taller than wide: it has a side to lie on (a pineapple; not a round fruit or a bowl)."""
        return self.aspect > 1.05

    @property
    def flared(self) -> bool:
        """Wider at the rim than at the foot (a bowl): turned over, it looks the other way round."""
        return self.flare > 1.1


@dataclass(frozen=True)
class EstimatorConfig:
    voxel: float = 0.01  # m
    min_pixels: int = 40  # role pixels a view needs to count the object as seen there
    lying_ratio: float = 0.72  # a tall fruit whose silhouette aspect falls below this share lies
    flare_margin: float = 0.5  # a flared container turned over: flare below 1 + this share of (flare − 1)
    phantom: float = 0.06  # m the hull may reach below an object's true base
    in_container: float = 0.8  # fruit inside the container's radius times this: it is in it
    key_radius_px: float = 6.0  # around a demo's grasp keypoint, at 640 px width
    shade_gate: bool = True  # a change of brightness alone is light drift, not an object (masks.ShadeGate)


class SceneEstimator:
    """Estimates the abstract scene from an observation; one per cell (it caches by frame)."""

    name = "vision"
    privileged = False

    def __init__(self, setup: CellSetup, colours: RoleColours, shapes: Mapping[str, RoleShape],
                 config: EstimatorConfig | None = None, grid: VoxelGrid | None = None) -> None:
        self.setup = setup
        self.colours = colours
        self.shapes = dict(shapes)
        self.config = config or EstimatorConfig()
        if grid is None:
            lo, hi = setup.layout.volume()
            grid = VoxelGrid(lo, hi, self.config.voxel, {c: setup.calibrations[c] for c in setup.cameras})
        self.grid = grid  # projecting the voxels takes seconds: estimators of one cell share it
        self._cache: OrderedDict[str, SceneEstimate] = OrderedDict()
        self.last_masks: dict[str, dict[str, NDArray[np.bool_]]] = {}

    # --- set-up ------------------------------------------------------------------------------

    @classmethod
    def learn(cls, setup: CellSetup, demos: Sequence[DemoSummary], specs: Mapping[str, TaskSpec],
              config: EstimatorConfig | None = None) -> SceneEstimator:
        """Colours and upright shapes of each role, from the demos' first views.

        A demo of a task that moves role R grasps R's object first, so the changed pixels around
        its first keypoint are R's colours; with the colours known, the hull of each role in the
        demos' first views (where everything stands, as a demonstrator leaves it) gives its shape.
        """
        cfg = config or EstimatorConfig()
        samples: dict[str, list[NDArray[np.uint8]]] = {r: [] for r in ROLES}
        for d in demos:
            spec = specs.get(d.task)
            if spec is None or spec.role not in samples:
                continue
            for cam in setup.cameras:
                img = d.images[cam]
                fg = foreground(setup.backgrounds[cam], img, gate=ShadeGate() if cfg.shade_gate else None)
                r = cfg.key_radius_px * img.shape[1] / 640
                samples[spec.role].append(disc_pixels(img, fg, d.keypoints[cam][0], r))
        missing = [r for r, s in samples.items() if not any(len(x) for x in s)]
        if missing:
            raise TetherError(f"the demos show no grasp of the {', '.join(missing)} (every role needs a task "
                              "that moves it, to learn what it looks like)")
        colours = RoleColours.learn(samples)
        probe = cls(setup, colours, {r: RoleShape(0.1, 0.05, 1.0, 1.0) for r in ROLES}, cfg)
        seen: dict[str, list[tuple[float, float, float, float]]] = {r: [] for r in ROLES}
        for d in demos:
            blobs = probe._blobs(d.images)
            for role, blob in blobs.items():
                if blob is None:
                    continue
                support = probe._support(blob, None)
                sil = probe._silhouettes(role)
                if support is None or support[0] == IN_CONTAINER or sil is None:
                    continue  # a fruit in the container shows only its top: not its standing shape
                seen[role].append((blob.top - support[1], blob.radius, *sil))
        shapes = {}
        for role in ROLES:
            if len(seen[role]) < 3:
                raise TetherError(f"could not measure the {role}'s shape in the demos' first views "
                                  f"({len(seen[role])} views); are the backgrounds of this cell?")
            shapes[role] = RoleShape(*(float(v) for v in np.median(np.array(seen[role]), axis=0)))
        return cls(setup, colours, shapes, cfg, grid=probe.grid)

    def _silhouettes(self, role: str) -> tuple[float, float] | None:
        """(aspect, flare) of the role's last masks: the smaller aspect of the two views, and the
        larger flare. A camera that looks steeply down into a near bowl sees its rim as an ellipse,
        no wider at the top (flare 0.9 against 1.4 in the other view, measured at the zone's corner
        by the right camera); turned over, a bowl is narrower at the top in both views."""
        sils = [silhouette(m) for m in self.last_masks.get(role, {}).values()]
        if not sils or any(s is None for s in sils):
            return None
        return min(s.aspect for s in sils if s), max(s.flare for s in sils if s)

    # --- estimation --------------------------------------------------------------------------

    def _masks(self, images: Mapping[str, NDArray[np.uint8]]) -> dict[str, dict[str, NDArray[np.bool_]]]:
        out: dict[str, dict[str, NDArray[np.bool_]]] = {r: {} for r in self.colours.roles}
        for cam in self.setup.cameras:
            fg = foreground(self.setup.backgrounds[cam], images[cam],
                            gate=ShadeGate() if self.config.shade_gate else None)
            for role, m in self.colours.label(images[cam], fg).items():
                out[role][cam] = m
        return out

    def _blobs(self, images: Mapping[str, NDArray[np.uint8]]) -> dict[str, Blob | None]:
        masks = self._masks(images)
        self.last_masks = masks
        out: dict[str, Blob | None] = {}
        for role, per_cam in masks.items():
            if any(m.sum() < self.config.min_pixels for m in per_cam.values()):
                out[role] = None
                continue
            out[role] = self.grid.largest_blob(self.grid.hull(per_cam))
        return out

    def _support(self, blob: Blob, container: Blob | None) -> tuple[str, float] | None:
        """The location under the object and its height: the container, or the highest surface
        below the object's base (allowing for the hull's phantom), or None."""
        xy = blob.centroid[:2]
        cfg = self.config
        if (container is not None and container is not blob
                and np.linalg.norm(xy - container.centroid[:2]) < cfg.in_container * container.radius):
            return IN_CONTAINER, container.bottom + self.setup.layout.container_floor
        best: tuple[str, float] | None = None
        for s in self.setup.layout.surfaces:
            if s.contains(xy) and s.z <= blob.bottom + cfg.phantom and blob.top > s.z and (
                    best is None or s.z > best[1]):
                best = (s.name, s.z)
        return best

    def estimate(self, observation: Observation) -> SceneEstimate:
        """The scene as the two static views show it (cached by the observation's frame id)."""
        key = observation.frame_id
        if key in self._cache:
            return self._cache[key]
        observation.require(self.setup.cameras)
        est = self.estimate_images(observation.images, key)
        self._cache[key] = est
        while len(self._cache) > 16:
            self._cache.popitem(last=False)
        return est

    def estimate_images(self, images: Mapping[str, NDArray[np.uint8]], frame_id: str = "") -> SceneEstimate:
        blobs = self._blobs(images)
        layout = self.setup.layout
        objects = {}
        for role in ROLES:
            blob = blobs.get(role)
            pixels = {c: int(m.sum()) for c, m in self.last_masks.get(role, {}).items()}
            if blob is None:
                objects[role] = self._unpaired(role, pixels)
                continue
            support = self._support(blob, blobs.get("container") if role == "fruit" else None)
            c = blob.centroid
            on_table = layout.table.contains(c[:2]) and blob.top > layout.table.z
            if support is None:
                where = "fallen" if not on_table else "unknown"
                objects[role] = ObjectEstimate(role, True, pixels, (float(c[0]), float(c[1]), blob.bottom),
                                               blob.top, None, blob.radius, where, None, on_table,
                                               layout.in_reach(c[:2]))
                continue
            where, z = support
            height = blob.top - z
            shape = self.shapes[role]
            sil = self._silhouettes(role)
            upright = True
            if sil is not None:
                aspect, flare = sil
                if shape.tall and aspect < self.config.lying_ratio * shape.aspect:
                    upright = False  # taller than wide when it stands: now wider than tall
                if shape.flared and flare < 1.0 + self.config.flare_margin * (shape.flare - 1.0):
                    upright = False  # its rim no longer on top
            objects[role] = ObjectEstimate(role, True, pixels, (float(c[0]), float(c[1]), float(z)), blob.top,
                                           float(height), blob.radius, where, bool(upright), on_table,
                                           layout.in_reach(c[:2]) or where != layout.table.name)
        return SceneEstimate(frame_id, objects)

    def _unpaired(self, role: str, pixels: dict[str, int]) -> ObjectEstimate:
        """An object not seen in both views. Gone from both: off the table. Seen in one only (the
        other camera's view is blocked, or it lies where only one camera looks, e.g. beside the
        robot's base): where that view's silhouette meets the table top, the one surface there."""
        layout = self.setup.layout
        seen = [c for c, n in pixels.items() if n >= self.config.min_pixels]
        if not seen:
            return ObjectEstimate(role, False, pixels, None, None, None, None, "fallen", None, False, False)
        cam = max(seen, key=lambda c: pixels[c])
        mask = self.last_masks[role][cam]
        ys, xs = np.nonzero(mask)
        bottom = ys >= ys.max() - 2
        foot = np.array([float(np.median(xs[bottom])), float(ys.max())])
        cal = self.setup.calibrations[cam]
        ray = np.linalg.inv(cal.K) @ np.r_[foot, 1.0]
        d = cal.world_from_camera[:3, :3] @ ray
        o = cal.world_from_camera[:3, 3]
        if d[2] >= -1e-6:
            return ObjectEstimate(role, False, pixels, None, None, None, None, "unknown", None, True, False)
        p = o + d * (layout.table.z - o[2]) / d[2]
        on_table = layout.table.contains(p[:2])
        where = layout.table.name if on_table else "fallen"
        return ObjectEstimate(role, False, pixels, (float(p[0]), float(p[1]), layout.table.z), None, None,
                              None, where, None, on_table, on_table and layout.in_reach(p[:2]))

    def locations(self, observation: Observation) -> dict[str, str]:
        return self.estimate(observation).locations
