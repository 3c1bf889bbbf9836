"""franky-sim (MuJoCo) with two additions the tests need.

* SIGUSR1 makes the simulated arm report a Cartesian reflex, as a real Franka does when a
  collision threshold trips: the server aborts the running motion with the libfranka status
  ``ReflexAborted``, holds the arm where it is, and reports robot mode ``Reflex`` with the
  ``cartesian_reflex`` error until the client asks for automatic error recovery.
* Lock-step control: while a motion runs, each simulated millisecond waits (up to 50 ms) for the
  client's command answering the state just sent. A real cell's real-time kernel makes the command
  arrive within the millisecond (or the arm stops with a communication reflex); on a loaded test
  host a starved client would otherwise leave a stale torque acting for many milliseconds and the
  arm would drift, a failure of the host rather than of the code under test.

Everything else is franky-sim unchanged. Run it only inside a private network namespace: its UDP
sockets bind 0.0.0.0.

    python tests/franky_cell.py [Q0 as 7 comma-separated rad]   # prints "ready <host>" when it
                                                                 # accepts connections
"""

from __future__ import annotations

import signal
import sys
import time

from franky_sim import FrankaRobotServer, SimulationServer
from franky_sim.franka_robot_protocol import (
    AutomaticErrorRecoveryCommand,
    AutomaticErrorRecoveryStatus,
    MoveStatus,
    RobotCommand,
    RobotMode,
    StateMotionGeneratorMode,
)
from franky_sim.franka_server import BaseCommand
from franky_sim.mujoco_simulator import MujocoSimulator

LOCKSTEP_WAIT_S = 0.05  # s a simulated millisecond waits for the client's command
CARTESIAN_REFLEX = 7  # index of cartesian_reflex in libfranka's error array
N_ERRORS = 41


class FaultyRobotServer(FrankaRobotServer):
    """A franky-sim robot server that can be told to trip a reflex, and runs in lock-step."""

    def _process_udp_commands(self) -> None:
        super()._process_udp_commands()
        if not self.current_motion_id:
            return
        deadline = time.monotonic() + LOCKSTEP_WAIT_S
        while not self._FrankaRobotServer__has_new_command and time.monotonic() < deadline:
            time.sleep(0.0001)
            super()._process_udp_commands()

    def __init__(self, *args, **kwargs) -> None:
        self.pending_fault = False
        self.in_reflex = False
        super().__init__(*args, **kwargs)

    def process_commands(self) -> None:
        if self.pending_fault and self.current_motion_id:
            BaseCommand.send_response(
                self._tcp_socket, RobotCommand.kMove, self.current_motion_id, MoveStatus.kReflexAborted
            )
            self.reset_current_motion_id()
            self.stop_motion(send_preemption_signal=False)
            # a reflex brakes the arm where it is (franky-sim would glide on to the last target)
            self._FrankaRobotServer__holding_q = tuple(self.robot.state.q)
            self.in_reflex = True
            self.pending_fault = False
        super().process_commands()

    @property
    def robot_state(self):
        state = FrankaRobotServer.robot_state.fget(self)
        if not self.in_reflex:
            return state
        bits = tuple(i == CARTESIAN_REFLEX for i in range(N_ERRORS))
        return state.replace(
            robot_mode=RobotMode.kReflex,
            errors=bits,
            reflex_reason=bits,
            motion_generator_mode=StateMotionGeneratorMode.kIdle,
        )


SERVERS: list[FaultyRobotServer] = []


def _recover(self: AutomaticErrorRecoveryCommand, server: FaultyRobotServer) -> None:
    server.in_reflex = False
    self.reply(AutomaticErrorRecoveryStatus.kSuccess)


class FaultySimulationServer(SimulationServer):
    def init(self) -> None:
        for robot in self.sim.robots:
            rs = FaultyRobotServer(robot, ["127.0.0.1"])
            rs.init()
            self.robot_servers.append(rs)
            SERVERS.append(rs)
        self.sim.start()


def main() -> None:
    AutomaticErrorRecoveryCommand.handle = _recover  # clears the injected reflex, then acknowledges

    def trip(_sig: int, _frame: object) -> None:
        for s in SERVERS:
            s.pending_fault = True

    signal.signal(signal.SIGUSR1, trip)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    q0 = [float(v) for v in sys.argv[1].split(",")] if len(sys.argv) > 1 else None
    with MujocoSimulator(enable_visualization=False) as sim:
        robot = sim.add_robot() if q0 is None else sim.add_robot(initial_q=q0, initial_hand_width=0.08)
        with FaultySimulationServer(sim) as server:
            print(f"ready {robot.hostname}", flush=True)
            server.run_forever()


if __name__ == "__main__":
    main()
