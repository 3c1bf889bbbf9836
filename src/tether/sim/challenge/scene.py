"""MJCF of the challenge fixtures: cabinet, tape and hook, pod and machine, board and sponge.

Every fixture is a free body with its origin at the centre of its base (placing it on the table
is ``z = 0``), so resets, the episode's object records and the oracle treat it like any object.
Fixtures are heavy (a cabinet of 20 kg does not slide when its door is pulled); the things the
robot moves are light. Geoms are visible and collide; they carry noise textures so image
features have something to match.
"""

from __future__ import annotations

import numpy as np

from tether import rotations
from tether.sim.challenge.config import (
    CabinetConfig,
    ChallengeConfig,
    PodConfig,
    TapeConfig,
    WipeConfig,
)
from tether.sim.scene import lathe_mesh, noise_texture

# a collision geom that is also seen (group 1), as the play world's static geoms are
_SOLID = 'contype="1" conaffinity="1" condim="4" group="1"'
_VISUAL = 'contype="0" conaffinity="0" group="2"'
HINGE_JOINT = "cabinet_hinge"
DOOR_BODY = "cabinet_door"
MARK_PREFIX = "wipe_mark"


def _f(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.ravel(v))


def _box_inertia(m: float, size) -> str:
    x, y, z = size
    return _f([m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12])


def _material(name: str, color, seed: int, repeat: str = "2 2", contrast: float = 0.45) -> str:
    tex = noise_texture(color, seed, contrast=contrast)
    return (f'<texture name="tex_{name}" type="2d" file="{tex}"/>'
            f'<material name="mat_{name}" texture="tex_{name}" texrepeat="{repeat}" texuniform="true"/>')


def free_bodies(part: ChallengeConfig) -> list[str]:
    """The free bodies a challenge scene adds (each has a ``<name>_joint`` free joint)."""
    return {
        "open-cabinet": ["cabinet"],
        "hang-tape": ["tape", "tape_holder", "hook"],
        "insert-pod": ["pod", "machine"],
        "wipe-board": ["board", "sponge"],
    }[part.task]


# --- cabinet -------------------------------------------------------------------------------------


def knob_offset(c: CabinetConfig) -> np.ndarray:
    """The knob stem's centre in the door (hinge) frame: where fingers close on it."""
    wd = c.width - 0.002
    return np.array([-c.door_thickness / 2 - c.stem[0] / 2, wd - c.knob_from_edge,
                     c.height - c.knob_below_top])


def hinge_offset(c: CabinetConfig) -> np.ndarray:
    """The hinge axis's foot in the cabinet frame (front, -y edge)."""
    return np.array([-c.depth / 2 - c.door_thickness / 2 - 0.001, -c.width / 2, 0.0])


def _cabinet(c: CabinetConfig) -> tuple[str, str]:
    d, w, h, t = c.depth, c.width, c.height, c.wall
    assets = (_material("cabinet", c.color, 301) + _material("cabinet_door", c.door_color, 302)
              + _material("cabinet_knob", c.knob_color, 303, contrast=0.3))
    walls = [
        ((d / 2, w / 2, t / 2), (0, 0, t / 2)),  # bottom
        ((d / 2, w / 2, t / 2), (0, 0, h - t / 2)),  # top
        ((d / 2, t / 2, h / 2), (0, w / 2 - t / 2, h / 2)),  # sides
        ((d / 2, t / 2, h / 2), (0, -w / 2 + t / 2, h / 2)),
        ((t / 2, w / 2 - t, h / 2 - t), (d / 2 - t / 2, 0, h / 2)),  # back
    ]
    geoms = "".join(f'<geom type="box" size="{_f(s)}" pos="{_f(p)}" material="mat_cabinet" {_SOLID} '
                    f'friction="0.9 0.01 0.001"/>' for s, p in walls)
    wd, hd = w - 0.002, h - 0.004
    k = knob_offset(c)
    stem_half = np.array(c.stem) / 2
    cap_half = np.array(c.cap) / 2
    cap_pos = k + np.array([-c.stem[0] / 2 - c.cap[0] / 2, 0, 0])
    door_m = c.door_mass
    body = f"""
    <body name="cabinet" pos="0 0 0">
      <freejoint name="cabinet_joint"/>
      <inertial mass="{c.mass}" pos="0 0 {h / 2:.5g}" diaginertia="{_box_inertia(c.mass, (d, w, h))}"/>
      {geoms}
      <body name="{DOOR_BODY}" pos="{_f(hinge_offset(c))}">
        <joint name="{HINGE_JOINT}" type="hinge" axis="0 0 1" range="0 {np.deg2rad(c.max_angle):.5g}"
               damping="{c.hinge_damping}" frictionloss="{c.hinge_friction}" armature="0.01"/>
        <inertial mass="{door_m}" pos="0 {wd / 2:.5g} {hd / 2:.5g}"
                  diaginertia="{_box_inertia(door_m, (c.door_thickness, wd, hd))}"/>
        <geom name="cabinet_door_panel" type="box" size="{_f([c.door_thickness / 2, wd / 2, hd / 2])}"
              pos="{_f([0, wd / 2, hd / 2 + 0.002])}" material="mat_cabinet_door" {_SOLID} friction="0.9 0.01 0.001"/>
        <geom name="cabinet_knob_stem" type="box" size="{_f(stem_half)}" pos="{_f(k)}"
              material="mat_cabinet_knob" {_SOLID} friction="1.0 0.02 0.002"/>
        <geom name="cabinet_knob_cap" type="box" size="{_f(cap_half)}" pos="{_f(cap_pos)}"
              material="mat_cabinet_knob" {_SOLID} friction="1.0 0.02 0.002"/>
      </body>
    </body>"""
    return assets, body


# --- tape and hook -------------------------------------------------------------------------------


def ring_rest_height(c: TapeConfig) -> float:
    """Height of the roll's centre above the holder's base when it rests on the two rails."""
    z_rail = 0.008 + c.rail_radius
    return float(z_rail + np.sqrt((c.outer_radius + c.rail_radius) ** 2 - (c.rail_spacing / 2) ** 2))


def arm_z(c: TapeConfig, along: float) -> float:
    """Height of the hook arm's axis ``along`` metres from the post towards the tip (hook frame)."""
    return float(c.arm_height - along * np.tan(np.deg2rad(c.arm_slope)))


def _tape(c: TapeConfig) -> tuple[str, str]:
    ro, ri, w = c.outer_radius, c.inner_radius, c.width
    prof = [(ri, -w / 2), (ro, -w / 2), (ro, w / 2), (ri, w / 2), (ri, -w / 2)]
    verts, faces, tex = lathe_mesh(prof, 40)
    assets = (f'<mesh name="mesh_tape" vertex="{verts}" face="{faces}" texcoord="{tex}"/>'
              + _material("tape", c.color, 311, repeat="4 1") + _material("hook", c.hook_color, 312, contrast=0.2)
              + _material("tape_holder", c.holder_color, 313))
    n = 16
    rm = (ro + ri) / 2
    half = [w / 2, (ro - ri) / 2, rm * np.tan(np.pi / n) * 1.04]
    ring = []
    for i in range(n):
        a = 2 * np.pi * i / n
        q = rotations.axis_angle_quat([1, 0, 0], a)
        ring.append(f'<geom type="box" size="{_f(half)}" pos="{_f([0, rm * np.cos(a), rm * np.sin(a)])}" '
                    f'quat="{_f(q)}" contype="1" conaffinity="1" condim="4" group="3" friction="1.0 0.02 0.002" '
                    f'solref="0.004 1"/>')
    sum_r2 = ro * ro + ri * ri
    i_ax, i_perp = c.mass * sum_r2 / 2, c.mass * (3 * sum_r2 + w * w) / 12
    mesh_q = rotations.axis_angle_quat([0, 1, 0], np.pi / 2)  # the lathe's z axis onto the roll's x axis
    tape = f"""
    <body name="tape" pos="0 0 0">
      <freejoint name="tape_joint"/>
      <inertial mass="{c.mass}" pos="0 0 0" diaginertia="{_f([i_ax, i_perp, i_perp])}"/>
      <geom name="tape_visual" type="mesh" mesh="mesh_tape" quat="{_f(mesh_q)}" material="mat_tape" {_VISUAL}/>
      {"".join(ring)}
    </body>"""
    a, rr = c.rail_spacing / 2, c.rail_radius
    zr = 0.008 + rr
    holder = f"""
    <body name="tape_holder" pos="0 0 0">
      <freejoint name="tape_holder_joint"/>
      <inertial mass="1.0" pos="0 0 0.008" diaginertia="{_box_inertia(1.0, (0.06, 0.07, 0.016))}"/>
      <geom type="box" size="0.03 0.035 0.004" pos="0 0 0.004" material="mat_tape_holder" {_SOLID} friction="0.9 0.01 0.001"/>
      <geom type="capsule" fromto="-0.022 {a:.5g} {zr:.5g} 0.022 {a:.5g} {zr:.5g}" size="{rr}"
            material="mat_tape_holder" {_SOLID} friction="0.9 0.01 0.001"/>
      <geom type="capsule" fromto="-0.022 {-a:.5g} {zr:.5g} 0.022 {-a:.5g} {zr:.5g}" size="{rr}"
            material="mat_tape_holder" {_SOLID} friction="0.9 0.01 0.001"/>
    </body>"""
    h, L, ra = c.arm_height, c.arm_length, c.arm_radius
    ht = arm_z(c, L)
    top = ht + ra + c.tip_rise
    hook = f"""
    <body name="hook" pos="0 0 0">
      <freejoint name="hook_joint"/>
      <inertial mass="4.0" pos="0 0 0.02" diaginertia="{_box_inertia(4.0, (0.08, 0.08, 0.04))}"/>
      <geom type="box" size="0.04 0.04 0.005" pos="0 0 0.005" material="mat_tape_holder" {_SOLID} friction="0.9 0.01 0.001"/>
      <geom name="hook_post" type="cylinder" fromto="0 0 0.01 0 0 {h + ra + c.post_lip:.5g}" size="{c.post_radius}"
            material="mat_hook" {_SOLID} friction="0.6 0.01 0.001"/>
      <geom name="hook_plate" type="box" size="{_f(np.array(c.plate) / 2)}"
            pos="{_f([c.post_radius + c.plate_gap + c.plate[0] / 2, 0, h - c.plate[2] / 2 + 0.04])}"
            material="mat_tape_holder" {_SOLID} friction="0.6 0.01 0.001"/>
      <geom name="hook_arm" type="capsule" fromto="0 0 {h:.5g} {-L:.5g} 0 {ht:.5g}" size="{ra}"
            material="mat_hook" {_SOLID} friction="0.6 0.01 0.001"/>
      <geom name="hook_tip" type="capsule" fromto="{-L:.5g} 0 {ht:.5g} {-L:.5g} 0 {top - c.tip_radius:.5g}"
            size="{c.tip_radius}" material="mat_hook" {_SOLID} friction="0.6 0.01 0.001"/>
    </body>"""
    return assets, tape + holder + hook


# --- pod and machine ------------------------------------------------------------------------------


def compartment_radius(c: PodConfig) -> float:
    return c.radius + c.clearance / 2


def _pod(c: PodConfig) -> tuple[str, str]:
    assets = _material("pod", c.color, 321) + _material("machine", c.machine_color, 322)
    r, h, m = c.radius, c.height, c.mass
    pod = f"""
    <body name="pod" pos="0 0 0">
      <freejoint name="pod_joint"/>
      <inertial mass="{m}" pos="0 0 {h / 2:.5g}" diaginertia="{_f([m * (3 * r * r + h * h) / 12] * 2 + [m * r * r / 2])}"/>
      <geom name="pod_geom" type="cylinder" size="{r} {h / 2:.5g}" pos="0 0 {h / 2:.5g}" material="mat_pod"
            {_SOLID} friction="1.0 0.02 0.002" solref="0.004 1"/>
    </body>"""
    sx, sy, sz = c.machine_size
    rc, wt, dep, cx = compartment_radius(c), c.wall, c.depth, c.compartment_x
    n = 20
    half = [wt / 2, (rc + wt / 2) * np.tan(np.pi / n) * 1.05, dep / 2]
    walls = []
    for i in range(n):
        a = 2 * np.pi * i / n
        q = rotations.axis_angle_quat([0, 0, 1], a)
        p = [cx + (rc + wt / 2) * np.cos(a), (rc + wt / 2) * np.sin(a), sz + dep / 2]
        walls.append(f'<geom type="box" size="{_f(half)}" pos="{_f(p)}" quat="{_f(q)}" material="mat_machine" '
                     f'{_SOLID} friction="0.5 0.01 0.001"/>')
    head_x0 = cx + rc + wt + 0.012
    head = [(head_x0 + sx / 2) / 2, 0.0, sz + 0.06]
    head_half = [(sx / 2 - head_x0) / 2, sy / 2, 0.06]
    machine = f"""
    <body name="machine" pos="0 0 0">
      <freejoint name="machine_joint"/>
      <inertial mass="6.0" pos="0 0 {sz / 2:.5g}" diaginertia="{_box_inertia(6.0, (sx, sy, sz))}"/>
      <geom name="machine_block" type="box" size="{_f([sx / 2, sy / 2, sz / 2])}" pos="0 0 {sz / 2:.5g}"
            material="mat_machine" {_SOLID} friction="0.9 0.01 0.001"/>
      <geom name="machine_head" type="box" size="{_f(head_half)}" pos="{_f(head)}" material="mat_machine"
            {_SOLID} friction="0.9 0.01 0.001"/>
      {"".join(walls)}
    </body>"""
    return assets, pod + machine


# --- board and sponge -----------------------------------------------------------------------------


def _wipe(c: WipeConfig) -> tuple[str, str]:
    assets = (_material("board", c.board_color, 331, repeat="1 1", contrast=0.12)
              + _material("sponge", c.sponge_color, 332))
    bx, by, bz = c.board_size
    marks = "".join(
        f'<geom name="{MARK_PREFIX}{i}" type="cylinder" size="{c.mark_radius} 0.0004" '
        f'pos="0 0 {bz + 0.0005:.5g}" rgba="{_f(c.mark_color)} 1" {_VISUAL}/>' for i in range(c.marks))
    board = f"""
    <body name="board" pos="0 0 0">
      <freejoint name="board_joint"/>
      <inertial mass="4.0" pos="0 0 {bz / 2:.5g}" diaginertia="{_box_inertia(4.0, (bx, by, bz))}"/>
      <geom name="board_geom" type="box" size="{_f([bx / 2, by / 2, bz / 2])}" pos="0 0 {bz / 2:.5g}"
            material="mat_board" {_SOLID} friction="0.4 0.01 0.001"/>
      {marks}
    </body>"""
    sx, sy, sz = c.sponge_size
    m = c.sponge_mass
    sponge = f"""
    <body name="sponge" pos="0 0 0">
      <freejoint name="sponge_joint"/>
      <inertial mass="{m}" pos="0 0 {sz / 2:.5g}" diaginertia="{_box_inertia(m, (sx, sy, sz))}"/>
      <geom name="sponge_geom" type="box" size="{_f([sx / 2, sy / 2, sz / 2])}" pos="0 0 {sz / 2:.5g}"
            material="mat_sponge" {_SOLID} friction="0.4 0.01 0.001" solref="{_f(c.sponge_solref)}"
            solimp="0.8 0.95 0.006"/>
    </body>"""
    return assets, board + sponge


def challenge_mjcf(part: ChallengeConfig) -> tuple[str, str]:
    """(asset XML, body XML) of a challenge task's fixtures."""
    f = part.fixtures
    if isinstance(f, CabinetConfig):
        return _cabinet(f)
    if isinstance(f, TapeConfig):
        return _tape(f)
    if isinstance(f, PodConfig):
        return _pod(f)
    assert isinstance(f, WipeConfig)
    return _wipe(f)
