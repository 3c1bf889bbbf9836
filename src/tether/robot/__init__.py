"""The real-robot kit: a Franka arm through franky (:class:`~tether.robot.franka.FrankaWorld`),
RealSense/OpenCV cameras, the cell file, ``tether robot check``, teleoperated demos and play's
person-in-the-loop reset, all behind :class:`tether.world.World`. Camera calibration is
world-neutral and lives in :mod:`tether.calibration`.

A world like the simulator: it never imports ``tether.sim`` (an import contract checks it), and
nothing heavy is imported here: franky, pyrealsense2 and pyspacemouse load only when a backend
that needs them is built, so ``tether`` works without the ``robot`` extra installed.
"""
