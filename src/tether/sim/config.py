"""Scene configuration: objects, placement regions, cameras and workspace, loaded from TOML.

A bad file raises :class:`~tether.errors.ConfigError` whose message starts with the dotted path of
the offending field (``objects.bowl.mass: must be > 0``), so users can fix their own layouts.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tether.config_fields import box as _box
from tether.config_fields import choice as _choice
from tether.config_fields import color as _color
from tether.config_fields import image_size as _image_size
from tether.config_fields import integer as _int
from tether.config_fields import interval as _interval
from tether.config_fields import number as _num
from tether.config_fields import parse_toml, read_toml
from tether.config_fields import required as _req
from tether.config_fields import table as _table
from tether.config_fields import unknown as _unknown
from tether.config_fields import vector as _vec
from tether.errors import ConfigError

if TYPE_CHECKING:
    from tether.sim.challenge.config import ChallengeConfig

OBJECT_KINDS = ("pineapple", "round_fruit", "bowl", "basket", "cup", "box")
ROLES = ("fruit", "container", "distractor")
TEXTURES = ("noise", "checker", "flat")
DEFAULT_CONFIG = "default.toml"


@dataclass(frozen=True)
class ObjectConfig:
    name: str
    kind: str
    role: str
    radius: float
    height: float
    mass: float
    color: tuple[float, float, float]
    texture: str = "noise"
    bottom_radius: float = 0.0


@dataclass(frozen=True)
class CameraConfig:
    name: str
    width: int
    height: int
    fovy: float
    position: tuple[float, float, float]
    look_at: tuple[float, float, float] | None = None
    mount: str = "world"  # "world" (static) or "hand" (wrist)
    read_noise: float = 0.0  # std of the sensor's per-pixel read noise (0-255 levels)
    gain_jitter: float = 0.0  # std of the per-frame exposure/gain flicker (fraction)


@dataclass(frozen=True)
class LightingConfig:
    """Small changes of the room's light between episodes (a real cell is never lit the same)."""

    intensity_jitter: float = 0.0  # std of each light's brightness change per episode (fraction)
    direction_jitter_deg: float = 0.0  # std of each light's direction change per episode


@dataclass(frozen=True)
class Region:
    x: tuple[float, float]
    y: tuple[float, float]


@dataclass(frozen=True)
class ShelfConfig:
    front_x: float
    depth: float
    y_range: tuple[float, float]
    board_heights: tuple[float, float]
    board_thickness: float
    color: tuple[float, float, float]
    texture: str

    @property
    def middle_z(self) -> float:
        return self.board_heights[0]


@dataclass(frozen=True)
class TableConfig:
    center: tuple[float, float]
    size: tuple[float, float]
    color: tuple[float, float, float]
    texture: str


CHARUCO_MOUNTS = ("table", "gripper")


@dataclass(frozen=True)
class CharucoConfig:
    """A ChArUco calibration board (a thin textured plate, visual only): off unless the scene file
    has a ``[charuco]`` table. ``position``/``rpy`` place the board frame (OpenCV's: origin at a
    corner, z into the board; rpy in degrees, extrinsic xyz): in the world for ``mount = "table"``
    (a mocap body a calibration step may move), in the TCP frame for ``mount = "gripper"`` (held
    by the hand, for hand-eye calibration)."""

    squares: tuple[int, int] = (7, 5)
    square_length: float = 0.04
    marker_length: float = 0.03
    dictionary: str = "DICT_5X5_100"
    position: tuple[float, float, float] = (0.35, 0.14, 0.001)
    rpy: tuple[float, float, float] = (180.0, 0.0, 0.0)  # face up on the table
    mount: str = "table"  # or "gripper"


@dataclass(frozen=True)
class SceneConfig:
    control_hz: int
    physics_substeps: int
    settle_seconds: float
    workspace_min: tuple[float, float, float]
    workspace_max: tuple[float, float, float]
    table: TableConfig
    shelf: ShelfConfig
    regions: dict[str, Region]
    min_separation: float
    yaw_range: tuple[float, float]
    distractors: int
    objects: dict[str, ObjectConfig]
    fruit: str
    container: str
    variants: dict[str, dict[str, str]]
    cameras: dict[str, CameraConfig]
    lighting: LightingConfig = field(default_factory=LightingConfig)
    source: str = field(default="<default>", compare=False)
    charuco: CharucoConfig | None = None
    # a challenge task's fixtures (tether.sim.challenge); None in the play world
    challenge: ChallengeConfig | None = None

    def region(self, surface: str, role: str | None = None) -> Region:
        """Where objects of ``role`` are placed on ``surface``: ``SURFACE_ROLE`` if given, else ``SURFACE``.

        Separate zones for the fruit and the container on the table keep demonstrated drop-off
        spots apart, as a person demonstrating would, so a warped place rarely lands on the other
        object.
        """
        return self.regions.get(f"{surface}_{role}", self.regions[surface])

    def fingerprint(self) -> str:
        """A short hash of the world: geometry, objects, cameras, physics, placement.

        Which objects play the fruit and container roles is left out, so a variant of a scene
        shares its fingerprint. Episodes carry it, so demos recorded in another world (a resized
        bowl, a moved camera) are caught before they are warped into this one.
        """
        d = asdict(self)
        for k in ("fruit", "container", "source"):
            d.pop(k)
        if d["charuco"] is None:  # scenes without a board keep the fingerprint they always had
            d.pop("charuco")
        if d["challenge"] is None:  # the play world's fingerprint predates challenge scenes
            d.pop("challenge")
        return hashlib.sha1(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:12]

    @property
    def timestep(self) -> float:
        return 1.0 / (self.control_hz * self.physics_substeps)

    @property
    def static_cameras(self) -> list[str]:
        return [n for n, c in self.cameras.items() if c.mount == "world"]

    def with_variant(self, variant: str | None) -> SceneConfig:
        """The same scene with the fruit and/or container swapped as the variant says."""
        if variant in (None, "", "default"):
            return self
        if variant not in self.variants:
            known = ", ".join(sorted(self.variants)) or "none"
            raise ConfigError(f"variants.{variant}: unknown variant (known: {known})")
        swap = self.variants[variant]
        return replace(
            self, fruit=swap.get("fruit", self.fruit), container=swap.get("container", self.container)
        )


# --- parsing ---------------------------------------------------------------------------------


def _parse_object(name: str, d: dict[str, Any]) -> ObjectConfig:
    p = f"objects.{name}"
    d = _table(d, p)
    _unknown(
        d,
        {"kind", "role", "radius", "height", "mass", "color", "texture", "bottom_radius"},
        p,
    )
    kind = _choice(_req(d, "kind", p), OBJECT_KINDS, f"{p}.kind")
    radius = _num(_req(d, "radius", p), f"{p}.radius", positive=True)
    height = _num(_req(d, "height", p), f"{p}.height", positive=True)
    bottom = _num(d.get("bottom_radius", radius), f"{p}.bottom_radius", positive=True)
    if kind in ("bowl", "basket", "cup") and bottom > radius:
        raise ConfigError(f"{p}.bottom_radius: must not exceed radius ({bottom} > {radius})")
    if radius > 0.3 or height > 0.4:
        raise ConfigError(f"{p}: radius/height too large for the table world ({radius}, {height})")
    return ObjectConfig(
        name=name,
        kind=kind,
        role=_choice(_req(d, "role", p), ROLES, f"{p}.role"),
        radius=radius,
        height=height,
        mass=_num(_req(d, "mass", p), f"{p}.mass", positive=True),
        color=_color(_req(d, "color", p), f"{p}.color"),
        texture=_choice(d.get("texture", "noise"), TEXTURES, f"{p}.texture"),
        bottom_radius=bottom,
    )


def _parse_camera(name: str, d: dict[str, Any]) -> CameraConfig:
    p = f"cameras.{name}"
    d = _table(d, p)
    _unknown(d, {"position", "look_at", "fovy", "width", "height", "mount", "read_noise", "gain_jitter"}, p)
    mount = _choice(d.get("mount", "world"), ("world", "hand"), f"{p}.mount")
    width, height = _image_size(d, p)
    fovy = _num(_req(d, "fovy", p), f"{p}.fovy", positive=True)
    if fovy >= 170:
        raise ConfigError(f"{p}.fovy: must be < 170 degrees, got {fovy}")
    look_at = None
    if mount == "world":
        look_at = _vec(_req(d, "look_at", p), 3, f"{p}.look_at")
    pos = _vec(_req(d, "position", p), 3, f"{p}.position")
    if look_at is not None and max(abs(a - b) for a, b in zip(pos, look_at, strict=True)) < 1e-6:
        raise ConfigError(f"{p}.look_at: must differ from position")
    return CameraConfig(
        name=name,
        width=width,
        height=height,
        fovy=fovy,
        position=pos,  # type: ignore[arg-type]
        look_at=look_at,  # type: ignore[arg-type]
        mount=mount,
        read_noise=_num(d.get("read_noise", 0.0), f"{p}.read_noise", lo=0.0),
        gain_jitter=_num(d.get("gain_jitter", 0.0), f"{p}.gain_jitter", lo=0.0),
    )


def parse_config(data: dict[str, Any], source: str = "<dict>") -> SceneConfig:
    """Validate a parsed TOML document and build a :class:`SceneConfig`."""
    data = _table(data, "<root>")
    _unknown(
        data,
        {"sim", "workspace", "table", "shelf", "placement", "objects", "scene", "variants", "cameras",
         "lighting", "charuco"},
        "<root>",
    )
    sim = _table(_req(data, "sim", "<root>"), "sim")
    control_hz = _int(_req(sim, "control_hz", "sim"), "sim.control_hz", lo=1)
    substeps = _int(_req(sim, "physics_substeps", "sim"), "sim.physics_substeps", lo=1)
    settle = _num(sim.get("settle_seconds", 0.4), "sim.settle_seconds", lo=0.0)

    wmin, wmax = _box(_req(data, "workspace", "<root>"), "workspace")

    t = _table(_req(data, "table", "<root>"), "table")
    table = TableConfig(
        center=_vec(_req(t, "center", "table"), 2, "table.center"),  # type: ignore[arg-type]
        size=_vec(_req(t, "size", "table"), 2, "table.size"),  # type: ignore[arg-type]
        color=_color(_req(t, "color", "table"), "table.color"),
        texture=_choice(t.get("texture", "noise"), TEXTURES, "table.texture"),
    )
    if min(table.size) <= 0:
        raise ConfigError(f"table.size: must be positive, got {list(table.size)}")

    s = _table(_req(data, "shelf", "<root>"), "shelf")
    boards = _interval(_req(s, "board_heights", "shelf"), "shelf.board_heights")
    shelf = ShelfConfig(
        front_x=_num(_req(s, "front_x", "shelf"), "shelf.front_x"),
        depth=_num(_req(s, "depth", "shelf"), "shelf.depth", positive=True),
        y_range=_interval(_req(s, "y_range", "shelf"), "shelf.y_range"),
        board_heights=boards,
        board_thickness=_num(_req(s, "board_thickness", "shelf"), "shelf.board_thickness", positive=True),
        color=_color(_req(s, "color", "shelf"), "shelf.color"),
        texture=_choice(s.get("texture", "noise"), TEXTURES, "shelf.texture"),
    )
    if boards[0] <= 0:
        raise ConfigError(f"shelf.board_heights[0]: must be above the table, got {boards[0]}")

    pl = _table(_req(data, "placement", "<root>"), "placement")
    regs = _table(_req(pl, "regions", "placement"), "placement.regions")
    regions: dict[str, Region] = {}
    # the two surfaces are required; SURFACE_ROLE zones are optional
    for rname in ("table", "shelf", *(n for n in regs if n not in ("table", "shelf"))):
        rp = f"placement.regions.{rname}"
        surface, _, role = rname.partition("_")
        if surface not in ("table", "shelf") or (role and role not in ROLES):
            raise ConfigError(f"{rp}: unknown region; expected table, shelf or SURFACE_ROLE with a role "
                              f"in {sorted(ROLES)}")
        r = _table(_req(regs, rname, "placement.regions"), rp)
        # objects are drawn from a region: one of its sides may be a single value
        regions[rname] = Region(x=_interval(_req(r, "x", rp), f"{rp}.x", allow_point=True),
                                y=_interval(_req(r, "y", rp), f"{rp}.y", allow_point=True))

    objs = _table(_req(data, "objects", "<root>"), "objects")
    objects = {name: _parse_object(name, od) for name, od in objs.items()}
    if not objects:
        raise ConfigError("objects: at least one object is required")

    sc = _table(_req(data, "scene", "<root>"), "scene")
    fruit = str(_req(sc, "fruit", "scene"))
    container = str(_req(sc, "container", "scene"))
    for key, name, role in (("fruit", fruit, "fruit"), ("container", container, "container")):
        if name not in objects:
            raise ConfigError(f"scene.{key}: no object named {name!r} in [objects]")
        if objects[name].role != role:
            raise ConfigError(f"scene.{key}: object {name!r} has role {objects[name].role!r}")

    variants: dict[str, dict[str, str]] = {}
    for vname, vd in _table(data.get("variants", {}), "variants").items():
        vp = f"variants.{vname}"
        vd = _table(vd, vp)
        _unknown(vd, {"fruit", "container"}, vp)
        for role, obj in vd.items():
            if obj not in objects:
                raise ConfigError(f"{vp}.{role}: no object named {obj!r} in [objects]")
            if objects[obj].role != role:
                raise ConfigError(f"{vp}.{role}: object {obj!r} has role {objects[obj].role!r}")
        variants[vname] = dict(vd)

    cams = _table(_req(data, "cameras", "<root>"), "cameras")
    cameras = {name: _parse_camera(name, cd) for name, cd in cams.items()}
    static = [n for n, c in cameras.items() if c.mount == "world"]
    if len(static) < 2:
        raise ConfigError("cameras: at least two static (mount = 'world') cameras are required")
    li = _table(data.get("lighting", {}), "lighting")
    _unknown(li, {"intensity_jitter", "direction_jitter_deg"}, "lighting")
    lighting = LightingConfig(
        intensity_jitter=_num(li.get("intensity_jitter", 0.0), "lighting.intensity_jitter", lo=0.0),
        direction_jitter_deg=_num(li.get("direction_jitter_deg", 0.0), "lighting.direction_jitter_deg",
                                  lo=0.0),
    )

    return SceneConfig(
        control_hz=control_hz,
        physics_substeps=substeps,
        settle_seconds=settle,
        workspace_min=wmin,  # type: ignore[arg-type]
        workspace_max=wmax,  # type: ignore[arg-type]
        table=table,
        shelf=shelf,
        regions=regions,
        min_separation=_num(pl.get("min_separation", 0.02), "placement.min_separation", lo=0.0),
        yaw_range=_interval(pl.get("yaw_range", [-180.0, 180.0]), "placement.yaw_range", allow_point=True),
        distractors=_int(pl.get("distractors", 0), "placement.distractors", lo=0),
        objects=objects,
        fruit=fruit,
        container=container,
        variants=variants,
        cameras=cameras,
        lighting=lighting,
        source=source,
        charuco=_parse_charuco(_table(data["charuco"], "charuco")) if "charuco" in data else None,
    )


def _parse_charuco(d: dict[str, Any]) -> CharucoConfig:
    p = "charuco"
    _unknown(d, {"squares", "square_length", "marker_length", "dictionary", "position", "rpy", "mount"}, p)
    c = CharucoConfig()
    sq = d.get("squares", list(c.squares))
    squares = (_int(sq[0], f"{p}.squares[0]", lo=2), _int(sq[1], f"{p}.squares[1]", lo=2)) \
        if isinstance(sq, list) and len(sq) == 2 else None
    if squares is None:
        raise ConfigError(f"{p}.squares: must be [columns, rows], got {sq!r}")
    square = _num(d.get("square_length", c.square_length), f"{p}.square_length", positive=True)
    marker = _num(d.get("marker_length", c.marker_length), f"{p}.marker_length", positive=True)
    if marker >= square:
        raise ConfigError(f"{p}.marker_length: must be below square_length ({marker} >= {square})")
    dictionary = d.get("dictionary", c.dictionary)
    if not isinstance(dictionary, str) or not dictionary.startswith("DICT_"):
        raise ConfigError(f"{p}.dictionary: must name an ArUco dictionary such as DICT_5X5_100, "
                          f"got {dictionary!r}")
    return CharucoConfig(squares, square, marker, dictionary,
                         _vec(d.get("position", list(c.position)), 3, f"{p}.position"),  # type: ignore[arg-type]
                         _vec(d.get("rpy", list(c.rpy)), 3, f"{p}.rpy"),  # type: ignore[arg-type]
                         _choice(d.get("mount", c.mount), CHARUCO_MOUNTS, f"{p}.mount"))


def read_packaged_or_file(name: str, path: str | Path | None, what: str) -> tuple[dict[str, Any], str]:
    """A parsed TOML and where it came from: ``path``, or the packaged ``configs/NAME`` when None."""
    if path is None:
        source = f"<tether>/{name}"
        return parse_toml(resources.files("tether.sim.configs").joinpath(name).read_text(), source), source
    return read_toml(path, what), str(Path(path))


def load_config(path: str | Path | None = None) -> SceneConfig:
    """Load a scene config from a TOML file, or the packaged default when ``path`` is None."""
    return parse_config(*read_packaged_or_file(DEFAULT_CONFIG, path, "config file"))
