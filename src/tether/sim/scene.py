"""Builds the MJCF world (table, open shelf, objects, cameras, robot) from a :class:`SceneConfig`.

Objects have their body origin at the centre of their base, so placing one on a surface is
``z = surface height``. Visuals are textured lathe meshes (smooth, with continuous texture so
image features have something to match); collisions are separate convex primitives: a flat-bottomed
cylinder for fruit (round collision shapes topple), and a ring of boxes plus a floor for containers
(a mesh would collide as its convex hull and fill the bowl).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from tether import rotations
from tether.geometry import look_at
from tether.sim import robot
from tether.sim.config import CameraConfig, ObjectConfig, SceneConfig

CONTAINER_KINDS = ("bowl", "basket", "cup")
WALL_THICKNESS = 0.006
BOTTOM_THICKNESS = 0.01
_TEXTURE_DIR = Path(tempfile.gettempdir()) / "tether-textures"

# Curved primitives (spheres, capsules, cylinders) are drawn as polygons of this many slices and
# stacks (MuJoCo's default: 28 x 16). With 16 slices a silhouette deviates from the true circle by
# r (1 - cos(pi / 16)) = 0.019 r, under a pixel for the objects in these views, and the software
# renderer draws far fewer triangles: 15-30 % less render time per frame. At 640x480 the images
# differ by 0.09 grey levels on average, nearly all of it faceted shading on the large cylinder
# near the cameras (benchmarks/results/sim_speed_s11/; sim_speed.py --tessellation compares).
RENDER_SLICES = 16
RENDER_STACKS = 10


def _f(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.ravel(v))


def noise_texture(color, seed: int, size: int = 256, contrast: float = 0.55,
                  kind: str = "noise") -> Path:
    """A non-repeating blotchy texture around ``color``, written once as PNG and reused.

    Multi-scale smoothed noise gives blobs at several sizes: features a descriptor can lock on at
    any camera distance, unlike repeating checkers.
    """
    key = hashlib.sha1(f"{_f(color)}|{seed}|{size}|{contrast}|{kind}|v2".encode()).hexdigest()[:16]
    path = _TEXTURE_DIR / f"{key}.png"
    if path.exists():
        return path
    rng = np.random.default_rng(seed)
    base = np.asarray(color, float)[None, None, :]
    if kind == "checker":
        n = 8
        idx = (np.arange(size) * n // size)
        pattern = ((idx[:, None] + idx[None, :]) % 2) * 2.0 - 1.0
    elif kind == "flat":
        pattern = np.zeros((size, size))
    else:
        pattern = np.zeros((size, size))
        for octave, weight in ((4, 1.0), (12, 0.6), (40, 0.35)):
            small = rng.standard_normal((octave, octave))
            pattern += weight * cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)
        pattern /= np.abs(pattern).max() + 1e-9
    shade = 1.0 + contrast * pattern[..., None]
    img = np.clip(base * shade, 0, 1)
    # a few crisp dark speckles: corners for keypoint matching
    if kind == "noise":
        for _ in range(size // 8):
            c = rng.integers(0, size, 2)
            r = int(rng.integers(2, 5))
            tone = rng.uniform(0.2, 0.5)
            cv2.circle(img, (int(c[0]), int(c[1])), r, (base[0, 0] * tone).tolist(), -1)
    _write_png_once(path, (img[..., ::-1] * 255).astype(np.uint8))
    return path


def _write_png_once(path: Path, image: np.ndarray) -> None:
    """Write ``image`` to ``path`` through a temporary file of this writer's own, then rename.

    Several processes (play's Ray workers, two jobs started together) build the same texture at
    once; each renames a complete file of its own into place, so none reads a half-written PNG and
    none loses its temporary file to another's rename.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem + ".", suffix=".tmp.png")
    os.close(fd)
    try:
        if not cv2.imwrite(tmp, image):
            raise OSError(f"could not write texture {path}")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def lathe_mesh(profile: list[tuple[float, float]], segments: int = 32) -> tuple[str, str, str]:
    """Revolve a (radius, z) profile about z: MJCF ``vertex``, ``face`` and ``texcoord`` strings.

    Each profile row is a ring of ``segments + 1`` vertices (the seam is duplicated so the texture
    wraps without a jump). A zero radius collapses the ring to the axis.
    """
    prof = np.asarray(profile, float)
    lengths = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(prof, axis=0), axis=1))]
    v_coord = lengths / max(lengths[-1], 1e-9)
    verts, tex = [], []
    for (r, z), tv in zip(prof, v_coord, strict=True):
        for k in range(segments + 1):
            a = 2 * np.pi * k / segments
            verts.append((r * np.cos(a), r * np.sin(a), z))
            tex.append((k / segments, tv))
    faces = []
    ring = segments + 1
    for i in range(len(prof) - 1):
        for k in range(segments):
            a, b = i * ring + k, i * ring + k + 1
            c, d = a + ring, b + ring
            faces.append((a, b, d))
            faces.append((a, d, c))
    return _f(np.array(verts)), " ".join(f"{a} {b} {c}" for a, b, c in faces), _f(np.array(tex))


def _visual_profile(obj: ObjectConfig) -> list[tuple[float, float]]:
    r, h = obj.radius, obj.height
    if obj.kind == "pineapple":
        zs = np.linspace(0, 1, 12)
        body = [(r * (0.55 + 0.45 * np.sin(np.pi * min(1.0, 0.15 + 0.85 * z))), z * h * 0.78)
                for z in zs]
        return [(0.0, 0.0), *body, (0.0, h * 0.78)]
    if obj.kind == "round_fruit":
        ts = np.linspace(-np.pi / 2, np.pi / 2, 14)
        return [(max(r * np.cos(t), 0.0), h * (0.5 + 0.5 * np.sin(t))) for t in ts]
    if obj.kind in CONTAINER_KINDS:
        rb, wt = obj.bottom_radius, WALL_THICKNESS
        return [
            (0.0, 0.0),
            (rb, 0.0),
            (r, h),
            (r - wt, h),
            (rb - wt, BOTTOM_THICKNESS),
            (0.0, BOTTOM_THICKNESS),
        ]
    half = obj.radius
    return [(0.0, 0.0), (half, 0.0), (half, obj.height), (0.0, obj.height)]


def _container_collision(obj: ObjectConfig, cls: str) -> str:
    """A floor plus a ring of wall boxes following the (possibly flared) container profile."""
    r, rb, h = obj.radius, obj.bottom_radius, obj.height
    n = 4 if obj.kind == "basket" else 16
    slant = np.hypot(r - rb, h)
    tilt = np.arctan2(r - rb, h)  # outward lean of the wall from vertical
    r_mid = 0.5 * (r + rb)
    half_w = r_mid * np.tan(np.pi / n) * 1.08
    geoms = [
        f'<geom class="{cls}" type="cylinder" size="{rb:.5g} {BOTTOM_THICKNESS / 2:.5g}" '
        f'pos="0 0 {BOTTOM_THICKNESS / 2:.5g}"/>'
        if obj.kind != "basket"
        else f'<geom class="{cls}" type="box" size="{rb:.5g} {rb:.5g} {BOTTOM_THICKNESS / 2:.5g}" '
        f'pos="0 0 {BOTTOM_THICKNESS / 2:.5g}"/>'
    ]
    for k in range(n):
        a = 2 * np.pi * k / n + (np.pi / 4 if obj.kind == "basket" else 0.0)
        # box frame: x radial (thickness), y tangential, z along the slanted wall
        c = np.array([np.cos(a), np.sin(a), 0.0])
        pos = c * (r_mid - WALL_THICKNESS / 2) + np.array([0, 0, h / 2])
        # rotate about z by a, then about the local y by tilt (lean outward)
        quat = rotations.quat_multiply(rotations.axis_angle_quat([0, 0, 1], a),
                                       rotations.axis_angle_quat([0, 1, 0], tilt))
        geoms.append(
            f'<geom class="{cls}" type="box" size="{WALL_THICKNESS / 2:.5g} {half_w:.5g} '
            f'{slant / 2:.5g}" pos="{_f(pos)}" quat="{_f(quat)}"/>'
        )
    return "\n".join(geoms)


def object_body(obj: ObjectConfig, seed: int) -> tuple[str, str]:
    """(asset XML, body XML) for one free object, body origin at the centre of its base."""
    name = obj.name
    tex_path = noise_texture(obj.color, seed, kind=obj.texture, contrast=0.6)
    verts, faces, tex = lathe_mesh(_visual_profile(obj), 24 if obj.kind == "basket" else 40)
    assets = [
        f'<texture name="tex_{name}" type="2d" file="{tex_path}"/>',
        f'<material name="mat_{name}" texture="tex_{name}" texrepeat="3 1" specular="0.2"/>',
        f'<mesh name="mesh_{name}" vertex="{verts}" face="{faces}" texcoord="{tex}"/>',
    ]
    cls = "object"
    r, h = obj.radius, obj.height
    geoms = [
        f'<geom name="{name}_visual" class="visual" type="mesh" mesh="mesh_{name}" '
        f'material="mat_{name}"/>'
    ]
    if obj.kind in CONTAINER_KINDS:
        geoms.append(_container_collision(obj, cls))
        com_z = h * 0.35
        inertia = obj.mass * r * r * 0.5
    elif obj.kind == "box":
        geoms = [
            f'<geom name="{name}_geom" class="{cls}" type="box" size="{r:.5g} {r:.5g} {h / 2:.5g}" '
            f'pos="0 0 {h / 2:.5g}" material="mat_{name}" group="1"/>'
        ]
        com_z, inertia = h / 2, obj.mass * (r * r + h * h) / 6
    else:
        body_h = h * 0.78 if obj.kind == "pineapple" else h
        geoms.append(
            f'<geom name="{name}_geom" class="{cls}" type="cylinder" size="{r * 0.95:.5g} '
            f'{body_h / 2:.5g}" pos="0 0 {body_h / 2:.5g}"/>'
        )
        if obj.kind == "pineapple":
            for k in range(5):
                a = 2 * np.pi * k / 5
                tip = np.array([np.cos(a) * r * 0.45, np.sin(a) * r * 0.45, h])
                base = np.array([0, 0, body_h * 0.97])
                geoms.append(
                    f'<geom class="visual" type="capsule" fromto="{_f(base)} {_f(tip)}" '
                    f'size="{r * 0.12:.4g}" rgba="0.15 0.55 0.12 1"/>'
                )
        com_z, inertia = body_h / 2, obj.mass * (3 * r * r + body_h * body_h) / 12
        if obj.kind == "pineapple":
            # a bean-bag base, as plush fruit toys have: it tips at 52 deg instead of 37
            com_z = body_h * 0.3
    body = f"""
    <body name="{name}" pos="0 0 0">
      <freejoint name="{name}_joint"/>
      <inertial mass="{obj.mass}" pos="0 0 {com_z:.5g}" diaginertia="{inertia:.5g} {inertia:.5g} {inertia:.5g}"/>
      {"".join(geoms)}
    </body>"""
    return "\n".join(assets), body


def _static_camera_xml(cam: CameraConfig) -> str:
    T = look_at(cam.position, cam.look_at)  # OpenCV convention: x right, y down, z forward
    x_axis, y_down = T[:3, 0], T[:3, 1]
    # MuJoCo cameras: x right, y up, looking along -z.
    return (
        f'<camera name="{cam.name}" pos="{_f(cam.position)}" xyaxes="{_f(x_axis)} {_f(-y_down)}" '
        f'fovy="{cam.fovy}"/>'
    )


def _shelf_xml(cfg: SceneConfig, tex_path: Path) -> str:
    s = cfg.shelf
    x0, x1 = s.front_x, s.front_x + s.depth
    y0, y1 = s.y_range
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    hx, hy, ht = s.depth / 2, (y1 - y0) / 2, s.board_thickness / 2
    parts = []
    for i, top in enumerate(s.board_heights):
        parts.append(
            f'<geom name="shelf_board{i}" class="static" type="box" size="{hx} {hy} {ht}" '
            f'pos="{cx} {cy} {top - ht}" material="mat_shelf"/>'
        )
    post_h = s.board_heights[-1] / 2
    for px in (x0 + 0.015, x1 - 0.015):
        for py in (y0 + 0.015, y1 - 0.015):
            parts.append(
                f'<geom class="static" type="box" size="0.015 0.015 {post_h}" '
                f'pos="{px} {py} {post_h}" material="mat_shelf_post"/>'
            )
    return "\n".join(parts)


CHARUCO_BODY = "charuco_board"
CHARUCO_GEOM = "charuco_plate"
CHARUCO_THICKNESS = 0.002


def plate_from_board(width: float, height: float) -> np.ndarray:
    """The board frame in the plate geom's frame: the top face's (-x, +y) corner, x along +x, y
    along -y, z down into the plate (how MuJoCo lays a 2-D texture on a box's top face)."""
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[:3, 3] = (-width / 2, height / 2, CHARUCO_THICKNESS / 2)
    return T


def _pose_attrs(T: np.ndarray) -> str:
    q = rotations.matrix_to_quat(T[:3, :3])
    return f'pos="{T[0, 3]:.6g} {T[1, 3]:.6g} {T[2, 3]:.6g}" quat="{q[0]:.8g} {q[1]:.8g} {q[2]:.8g} {q[3]:.8g}"'


def charuco_xml(cfg: SceneConfig) -> tuple[str, str, str]:
    """(asset XML, world body XML, hand geom XML) of the scene's ChArUco board; empty without
    one. The texture is the board cv2.aruco draws, written once. On the table the board is a
    mocap body at its configured pose; in the gripper a geom of the hand at its pose in the TCP
    frame."""
    c = cfg.charuco
    if c is None:
        return "", "", ""
    from tether.calibration.board import CharucoSpec

    spec = CharucoSpec(c.squares, c.square_length, c.marker_length, c.dictionary)
    key = hashlib.sha1(repr(spec.to_dict()).encode()).hexdigest()[:16]
    path = _TEXTURE_DIR / f"charuco-{key}.png"
    if not path.exists():
        _write_png_once(path, spec.image(pixels_per_metre=4000.0))
    w, h = spec.size
    asset = (f'<texture name="tex_charuco" type="2d" file="{path}"/>'
             f'<material name="mat_charuco" texture="tex_charuco" texrepeat="1 1" specular="0" shininess="0"/>')
    T = np.eye(4)
    T[:3, :3] = rotations.quat_to_matrix(rotations.euler_quat("xyz", np.radians(c.rpy)))
    T[:3, 3] = c.position
    plate = np.linalg.inv(plate_from_board(w, h))
    geom = (f'<geom name="{CHARUCO_GEOM}" type="box" size="{w / 2:.6g} {h / 2:.6g} {CHARUCO_THICKNESS / 2}" '
            f'material="mat_charuco" contype="0" conaffinity="0" group="2" mass="0"')
    if c.mount == "gripper":
        hand_from_tcp = np.eye(4)
        hand_from_tcp[2, 3] = robot.TCP_OFFSET
        return asset, "", f"{geom} {_pose_attrs(hand_from_tcp @ T @ plate)}/>"
    body = f'<body name="{CHARUCO_BODY}" mocap="true" {_pose_attrs(T @ plate)}>{geom}/></body>'
    return asset, body, ""


def build_mjcf(cfg: SceneConfig, distractor_names: list[str] | None = None) -> str:
    """The whole world as an MJCF string. Only the active fruit and container are built."""
    active = [cfg.objects[cfg.fruit], cfg.objects[cfg.container]]
    active += [cfg.objects[n] for n in (distractor_names or [])]
    assets, bodies = [], []
    for i, obj in enumerate(active):
        a, b = object_body(obj, seed=101 + 17 * i + sum(map(ord, obj.name)))
        assets.append(a)
        bodies.append(b)
    if cfg.challenge is not None:  # a challenge task's fixtures (tether.sim.challenge)
        from tether.sim.challenge.scene import challenge_mjcf

        a, b = challenge_mjcf(cfg.challenge)
        assets.append(a)
        bodies.append(b)
    t = cfg.table
    table_tex = noise_texture(t.color, 7, size=512, contrast=0.35, kind=t.texture)
    shelf_tex = noise_texture(cfg.shelf.color, 11, size=256, contrast=0.3, kind=cfg.shelf.texture)
    board_asset, board_body, board_in_hand = charuco_xml(cfg)
    assets.append(board_asset)
    bodies.append(board_body)
    wrist = next((c for c in cfg.cameras.values() if c.mount == "hand"), None)
    cams = "\n".join(_static_camera_xml(c) for c in cfg.cameras.values() if c.mount == "world")
    tx, ty = t.center
    sx, sy = t.size[0] / 2, t.size[1] / 2
    return f"""
<mujoco model="tether_play_world">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{cfg.timestep:.8g}" cone="elliptic" impratio="10" integrator="implicitfast"/>
  <size memory="64M"/>
  <visual>
    <quality shadowsize="0" offsamples="0" numslices="{RENDER_SLICES}" numstacks="{RENDER_STACKS}"/>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0.05 0.05 0.05"/>
  </visual>
  <default>
    {robot.panda_defaults()}
    <default class="static">
      <geom contype="1" conaffinity="1" condim="3" friction="0.9 0.01 0.001" group="1"/>
    </default>
    <default class="object">
      <geom contype="1" conaffinity="1" condim="4" friction="1.0 0.02 0.002" group="3"
            solref="0.004 1" rgba="0.5 0.5 0.5 1"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
  </default>
  <asset>
    {robot.panda_assets()}
    <texture name="tex_table" type="2d" file="{table_tex}"/>
    <material name="mat_table" texture="tex_table" texrepeat="3 3" texuniform="true"/>
    <texture name="tex_shelf" type="2d" file="{shelf_tex}"/>
    <material name="mat_shelf" texture="tex_shelf" texrepeat="4 4" texuniform="true"/>
    <material name="mat_shelf_post" rgba="0.35 0.3 0.25 1"/>
    <material name="mat_floor" rgba="0.3 0.32 0.36 1"/>
    <material name="mat_wall" rgba="0.74 0.76 0.80 1"/>
    {"".join(assets)}
  </asset>
  <worldbody>
    <light name="key" pos="0.4 -0.4 1.8" dir="0 0.2 -1" diffuse="0.55 0.55 0.55" castshadow="false"/>
    <light name="fill" pos="0.6 0.8 1.5" dir="0 -0.4 -1" diffuse="0.25 0.25 0.25" castshadow="false"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.75" material="mat_floor" class="static"/>
    <geom name="wall_back" type="box" size="0.02 2.2 1.2" pos="1.9 0 0.4" material="mat_wall" class="visual"/>
    <geom name="wall_left" type="box" size="2.2 0.02 1.2" pos="0.4 1.9 0.4" material="mat_wall" class="visual"/>
    <geom name="wall_right" type="box" size="2.2 0.02 1.2" pos="0.4 -1.9 0.4" material="mat_wall" class="visual"/>
    <geom name="wall_front" type="box" size="0.02 2.2 1.2" pos="-1.2 0 0.4" material="mat_wall" class="visual"/>
    <geom name="table" class="static" type="box" size="{sx} {sy} 0.02" pos="{tx} {ty} -0.02"
          material="mat_table"/>
    {_shelf_xml(cfg, shelf_tex)}
    {cams}
    {robot.panda_body(wrist.name if wrist else None,
                      wrist.position if wrist else (0.06, 0, 0.02),
                      wrist.fovy if wrist else 75.0, hand_extra=board_in_hand)}
    {"".join(bodies)}
  </worldbody>
  <equality>{robot.panda_equality()}</equality>
  <actuator>{robot.panda_actuators()}</actuator>
</mujoco>
"""
