"""A Franka Panda in MJCF, built from the robot's public kinematic and inertial facts.

The kinematic chain uses the Franka (modified DH) parameters, the real joint limits and
approximate link masses. Links are capsules: simple, fast to render and collide. Bodies carry
``gravcomp="1"`` (gravity compensation must live in the XML; setting it at run time does
nothing) and joints are driven by stiff position servos, so the arm holds its pose within a
millimetre. The gripper is a pair of coupled slide fingers on one stiff position actuator.
"""

from __future__ import annotations

import numpy as np

JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 8))
# Franka Emika Panda joint limits (rad).
JOINT_LIMITS = np.array(
    [
        [-2.8973, 2.8973],
        [-1.7628, 1.7628],
        [-2.8973, 2.8973],
        [-3.0718, -0.0698],
        [-2.8973, 2.8973],
        [-0.0175, 3.7525],
        [-2.8973, 2.8973],
    ]
)
HOME_QPOS = np.array([0.0, -0.6, 0.0, -2.3, 0.0, 1.7, 0.785])
FINGER_OPEN = 0.04  # per finger (m): 8 cm total opening
FINGER_SQUEEZE = -0.035  # closed-gripper servo target, beyond the stop
TCP_OFFSET = 0.1034  # flange to fingertip centre along the hand z axis (m)
TCP_SITE = "tcp"
HAND_BODY = "hand"

# (mass kg, centre of mass in link frame, diagonal inertia) per link, approximated from the
# published Panda dynamic identification. Gravity compensation makes the exact values uncritical.
_INERTIA = {
    "link0": (2.9, (-0.025, 0.0, 0.06), (0.009, 0.012, 0.012)),
    "link1": (4.97, (0.0, -0.004, -0.15), (0.70, 0.70, 0.009)),
    "link2": (0.65, (0.0, -0.03, 0.03), (0.008, 0.03, 0.03)),
    "link3": (3.23, (0.04, 0.03, -0.07), (0.037, 0.036, 0.011)),
    "link4": (3.59, (-0.05, 0.10, 0.03), (0.026, 0.019, 0.028)),
    "link5": (1.23, (-0.01, 0.04, -0.11), (0.036, 0.028, 0.009)),
    "link6": (1.67, (0.06, -0.01, 0.01), (0.002, 0.004, 0.005)),
    "link7": (0.74, (0.01, 0.01, 0.08), (0.013, 0.010, 0.006)),
    "hand": (0.73, (0.0, 0.0, 0.03), (0.0025, 0.0005, 0.0024)),
}


def _inertial(link: str) -> str:
    m, c, i = _INERTIA[link]
    return (
        f'<inertial mass="{m}" pos="{c[0]} {c[1]} {c[2]}" diaginertia="{i[0]} {i[1]} {i[2]}"/>'
    )


def panda_defaults() -> str:
    """MJCF <default> classes for the arm (self-collision off, environment contact on)."""
    return """
    <default class="panda">
      <joint armature="0.1" damping="1"/>
      <geom type="capsule" contype="2" conaffinity="1" condim="3" rgba="0.95 0.95 0.95 1"
            material="panda_white" group="1"/>
      <default class="finger">
        <geom type="box" condim="4" friction="1.6 0.02 0.002" solref="0.004 1" solimp="0.95 0.99 0.001"
              priority="1" material="panda_dark"/>
      </default>
    </default>
"""


def panda_assets() -> str:
    return """
    <material name="panda_white" rgba="0.93 0.93 0.93 1" specular="0.3"/>
    <material name="panda_dark" rgba="0.18 0.18 0.2 1"/>
    <material name="panda_joint" rgba="0.3 0.3 0.32 1"/>
"""


def panda_body(wrist_camera: str | None = None, wrist_pos=(0.06, 0.0, 0.02), wrist_fovy=75.0,
               fingers: bool = True, hand_extra: str = "") -> str:
    """The kinematic tree from the base (at the world origin) to the fingertips; ``hand_extra``
    is XML added to the hand body (a calibration board it holds)."""
    cam = ""
    if wrist_camera:
        # MuJoCo cameras look along their -z; point it along the hand's +z (the approach axis).
        x, y, z = wrist_pos
        cam = (
            f'<camera name="{wrist_camera}" pos="{x} {y} {z}" xyaxes="0 -1 0 -1 0 0" '
            f'fovy="{wrist_fovy}"/>'
        )
    finger_xml = ""
    if fingers:
        finger_xml = f"""
              <body name="left_finger" pos="0 0 0.0584">
                <inertial mass="0.015" pos="0 0.01 0.027" diaginertia="2e-5 2e-5 5e-6"/>
                <joint name="finger_left" type="slide" axis="0 1 0" range="0 {FINGER_OPEN}"
                       armature="0.05" damping="5"/>
                <geom class="finger" name="left_pad" size="0.011 0.008 0.027" pos="0 0.008 0.027"/>
              </body>
              <body name="right_finger" pos="0 0 0.0584">
                <inertial mass="0.015" pos="0 -0.01 0.027" diaginertia="2e-5 2e-5 5e-6"/>
                <joint name="finger_right" type="slide" axis="0 -1 0" range="0 {FINGER_OPEN}"
                       armature="0.05" damping="5"/>
                <geom class="finger" name="right_pad" size="0.011 0.008 0.027" pos="0 -0.008 0.027"/>
              </body>"""
    return f"""
    <body name="link0" childclass="panda" gravcomp="1">
      {_inertial("link0")}
      <geom name="link0_geom" type="cylinder" size="0.075 0.07" pos="0 0 0.07" material="panda_joint"/>
      <body name="link1" pos="0 0 0.333" gravcomp="1">
        {_inertial("link1")}
        <joint name="joint1" axis="0 0 1" range="{JOINT_LIMITS[0, 0]} {JOINT_LIMITS[0, 1]}"/>
        <geom fromto="0 0 -0.19 0 0 -0.03" size="0.065"/>
        <body name="link2" quat="0.7071068 -0.7071068 0 0" gravcomp="1">
          {_inertial("link2")}
          <joint name="joint2" axis="0 0 1" range="{JOINT_LIMITS[1, 0]} {JOINT_LIMITS[1, 1]}"/>
          <geom type="cylinder" fromto="0 0 -0.06 0 0 0.06" size="0.062" material="panda_joint"/>
          <geom fromto="0 0 0 0 -0.24 0" size="0.06"/>
          <body name="link3" pos="0 -0.316 0" quat="0.7071068 0.7071068 0 0" gravcomp="1">
            {_inertial("link3")}
            <joint name="joint3" axis="0 0 1" range="{JOINT_LIMITS[2, 0]} {JOINT_LIMITS[2, 1]}"/>
            <geom fromto="0 0 -0.08 0 0 -0.01" size="0.058"/>
            <body name="link4" pos="0.0825 0 0" quat="0.7071068 0.7071068 0 0" gravcomp="1">
              {_inertial("link4")}
              <joint name="joint4" axis="0 0 1" range="{JOINT_LIMITS[3, 0]} {JOINT_LIMITS[3, 1]}"/>
              <geom type="cylinder" fromto="0 0 -0.06 0 0 0.06" size="0.058" material="panda_joint"/>
              <geom fromto="0 0 0 -0.0825 0.08 0" size="0.055"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.7071068 -0.7071068 0 0" gravcomp="1">
                {_inertial("link5")}
                <joint name="joint5" axis="0 0 1" range="{JOINT_LIMITS[4, 0]} {JOINT_LIMITS[4, 1]}"/>
                <geom fromto="0 0 -0.29 0 0 -0.06" size="0.05"/>
                <geom fromto="0 0.06 -0.22 0 0.06 -0.04" size="0.03"/>
                <body name="link6" quat="0.7071068 0.7071068 0 0" gravcomp="1">
                  {_inertial("link6")}
                  <joint name="joint6" axis="0 0 1" range="{JOINT_LIMITS[5, 0]} {JOINT_LIMITS[5, 1]}"/>
                  <geom type="cylinder" fromto="0 0 -0.05 0 0 0.04" size="0.05" material="panda_joint"/>
                  <geom fromto="0 0 0 0.088 0 0" size="0.045"/>
                  <body name="link7" pos="0.088 0 0" quat="0.7071068 0.7071068 0 0" gravcomp="1">
                    {_inertial("link7")}
                    <joint name="joint7" axis="0 0 1" range="{JOINT_LIMITS[6, 0]} {JOINT_LIMITS[6, 1]}"/>
                    <geom type="cylinder" fromto="0 0 -0.03 0 0 0.09" size="0.045" material="panda_joint"/>
                    <body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834" gravcomp="1">
                      {_inertial("hand")}
                      <geom name="hand_geom" type="box" size="0.022 0.095 0.025" pos="0 0 0.03"/>
                      <geom type="cylinder" size="0.035 0.01" pos="0 0 0.005" material="panda_joint"/>
                      <site name="{TCP_SITE}" pos="0 0 {TCP_OFFSET}" size="0.006" rgba="1 0 0 0.6"
                            group="4"/>
                      {cam}
                      {hand_extra}
                      {finger_xml}
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
"""


def panda_actuators(fingers: bool = True) -> str:
    """Stiff joint position servos (Menagerie-like gains) and the gripper servo."""
    gains = [4500, 4500, 3500, 3500, 2000, 2000, 2000]
    lines = []
    for i, kp in enumerate(gains):
        lo, hi = JOINT_LIMITS[i]
        lines.append(
            f'<position name="act{i + 1}" joint="joint{i + 1}" kp="{kp}" dampratio="1" '
            f'ctrlrange="{lo} {hi}" forcerange="-87 87"/>'
        )
    if fingers:
        # ctrl is the per-finger opening. Closing aims past the closed stop (FINGER_SQUEEZE), so
        # the fingers press with a force (clipped at 45 N) even on a thin wall.
        lines.append(
            f'<position name="gripper" joint="finger_left" kp="800" kv="20" '
            f'ctrlrange="{FINGER_SQUEEZE} {FINGER_OPEN}" forcerange="-45 45"/>'
        )
    return "\n".join(lines)


def panda_equality(fingers: bool = True) -> str:
    if not fingers:
        return ""
    return '<joint joint1="finger_left" joint2="finger_right" polycoef="0 1 0 0 0" solref="0.005 1"/>'


def robot_only_xml() -> str:
    """The arm alone (no fingers, no scene) for inverse kinematics."""
    return f"""
<mujoco model="panda_ik">
  <compiler angle="radian"/>
  <default>{panda_defaults()}</default>
  <asset>{panda_assets()}</asset>
  <worldbody>{panda_body(fingers=False)}</worldbody>
</mujoco>
"""
