"""The real-robot kit: a Franka arm through franky, RealSense/OpenCV cameras, ChArUco calibration
and teleoperated demos, all behind :class:`tether.world.World`.

Nothing heavy is imported here: franky, pyrealsense2 and pyspacemouse load only when a backend that
needs them is built, so ``tether`` works without the ``robot`` extra installed.
"""
