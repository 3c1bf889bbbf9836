"""Camera calibration with a ChArUco board, for any world: intrinsics from several views,
camera-to-robot extrinsics from a board at a known pose or held by the gripper (hand-eye), and the
calibration file every world reads.

World-neutral on purpose: a real cell (``tether.robot``) and the simulator (``tether.sim``, which
renders the same board) run the same procedures; only who moves the board differs (a person, or
the simulator), behind :class:`tether.calibration.procedure.BoardHandler`.
"""
