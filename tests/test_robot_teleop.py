"""Teleoperation with scripted input events: through the real SimWorld (one execute per tick) and
through a world with a stream of its own, into LeRobot v3 datasets."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from tether.robot.teleop import (
    KeyboardInput,
    SpaceMouseInput,
    TeleopSession,
    integrate,
    keys_command,
    parse_script,
    scripted_keys,
    spacemouse_command,
)
from tether.rotations import angle_between
from tether.world import Observation, Outcome, RobotState, Workspace


@pytest.fixture(scope="module")
def cell():
    """The real SimWorld with two small cameras: teleop talks to it only as a World."""
    from dataclasses import replace

    from tether.sim.config import load_config
    from tether.sim.world import SimWorld

    base = load_config()
    cams = {c: replace(base.cameras[c], width=96, height=72) for c in ("left", "right")}
    with SimWorld(replace(base, cameras=cams)) as w:
        yield w


def test_keys_map_to_twists_gripper_and_episode_end():
    c = keys_command("wd ")
    assert c.twist[0] > 0 and c.twist[1] < 0 and c.toggle_gripper and c.end is None
    assert keys_command("\r").end == "success" and keys_command("z").end == "discard"


def test_spacemouse_states_map_to_the_same_commands():
    state = SimpleNamespace(x=0.5, y=0.0, z=-1.0, roll=0.0, pitch=0.02, yaw=0.3, buttons=[1, 0])
    c = spacemouse_command(state, [0, 0])
    assert c.twist[0] > 0 and c.twist[2] < 0 and c.twist[4] == 0 and c.twist[5] > 0  # pitch in the deadband
    assert c.toggle_gripper and spacemouse_command(state, [1, 0]).toggle_gripper is False  # press, not hold

    class Device:
        def __init__(self, states):
            self.states = iter(states)

        def read(self):
            return next(self.states)

    dev = SpaceMouseInput(
        device=Device([state, state, SimpleNamespace(**{**vars(state), "buttons": [0, 1]})])
    )
    cmds = [dev.poll() for _ in range(3)]
    assert [c.toggle_gripper for c in cmds] == [True, False, False] and cmds[2].end == "success"


def test_integration_stays_in_the_workspace_and_turns_about_base_axes():
    a = np.r_[0.5, 0.0, 0.2, 0.0, 1.0, 0.0, 0.0, 0.0]
    c = keys_command("rrru")
    b = integrate(a, c, 1.0, np.array([0.2, -0.6, -0.1]), np.array([1.0, 0.6, 0.3]))
    assert b[2] == pytest.approx(0.3) and angle_between(a[3:7], b[3:7]) == pytest.approx(0.8, abs=1e-6)


def test_key_scripts_parse_into_ticks():
    assert parse_script("f x3\nspace\n- x2\nr+w\n# note\nenter\n") == ["f"] * 3 + [" ", "", "", "rw", "\r"]
    with pytest.raises(ValueError, match="line 1: unknown key 'jump'"):
        parse_script("jump")
    with pytest.raises(ValueError, match="line 2: expected 'KEYS"):
        parse_script("f\nf 3 4")
    src = scripted_keys(["w"])
    assert src() == ["w"] and src() == ["q"]  # a script that runs out quits


def test_keyboard_teleop_in_sim_records_kept_episodes_only(cell, tmp_path):
    from tether.data import EpisodeDataset

    ds = EpisodeDataset.create(tmp_path / "teleop", 15, {"left": (72, 96), "right": (72, 96)})
    # idle ticks first (not recorded); episode 1: down, close, up, success; episode 2: discarded;
    # episode 3: a short failure
    script = [""] * 4 + ["f"] * 10 + [" "] + [""] * 8 + ["r"] * 6 + ["\r"] + ["w"] * 5 + ["z"]
    script += ["a"] * 3 + ["x"]
    views = []
    s = TeleopSession(
        cell,
        KeyboardInput(scripted_keys(script)),
        ds,
        "pineapple-table-bowl",
        "teleop test",
        view=lambda obs, a: views.append(a[2]),
        realtime=False,
    )
    start = cell.observe().robot.tcp_position.copy()
    res = s.run(3)
    assert res.kept == [0, 1] and res.discarded == 1 and res.successes == 1 and not res.quit
    back = EpisodeDataset.open(tmp_path / "teleop")
    ep = back.read(0)
    assert len(ep) == 10 + 1 + 8 + 6 + 1 and ep.success and ep.metadata["source"] == "teleop"
    assert ep.metadata["success_by"] == "operator" and ep.metadata["stream"]["steps"] == 25
    assert ep.actions[10, 7] == 1.0 and ep.actions[0, 7] == 0.0  # the gripper closed at the toggle
    z = ep.state[:, 10]  # the arm went down 10 ticks at 0.15 m/s, then up
    np.testing.assert_allclose(ep.state[0, 8:11], start, atol=1e-6)  # idle ticks moved nothing
    assert z[10] < start[2] - 0.07 and z[-1] > z[18] + 0.03
    assert set(ep.calibration) == {"left", "right"} and ep.frames["left"].shape == (len(ep), 72, 96, 3)
    assert not back.read(1).success and len(back.read(1)) == 4
    assert len(views) == 10 + 1 + 8 + 6 + 5 + 3


class RefusingWorld:
    """A World whose stream refuses the third target (as FrankaStream does on a fault)."""

    cameras = ("c",)
    workspace = Workspace((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
    control_hz = 15.0

    def __init__(self) -> None:
        self.sent: list[np.ndarray] = []

    def observe(self, cameras=None) -> Observation:
        p = self.sent[-1][:3] if self.sent else np.zeros(3)
        st = RobotState(p, np.array([0.0, 1.0, 0.0, 0.0]), 0.08, False, np.zeros(7))
        return Observation({"c": np.zeros((4, 4, 3), np.uint8)}, {}, st, 0.0, f"f{len(self.sent)}")

    def stream(self):
        world = self

        class Stream:
            reason = None

            def send(self, action):
                world.sent.append(np.asarray(action))
                if len(world.sent) == 3:
                    self.reason = "the arm stopped: reflex"
                return self.reason

            def close(self) -> Outcome:
                stopped = self.reason is not None
                return Outcome(None, len(world.sent), 0.2, aborted=stopped, reason=self.reason)

        return Stream()


def test_a_stream_that_stops_ends_the_episode_as_an_aborted_failure(tmp_path):
    from tether.data import EpisodeDataset

    world = RefusingWorld()
    ds = EpisodeDataset.create(tmp_path / "t", 15, {"c": (4, 4)})
    res = TeleopSession(world, KeyboardInput(scripted_keys(["w"] * 10)), ds, "t", "t", realtime=False).run(1)
    assert res.kept == [0] and res.aborted == 1 and res.successes == 0
    ep = ds.read(0)
    assert len(world.sent) == 3 and len(ep) == 4 and not ep.success
    assert ep.metadata["aborted"] and "reflex" in ep.metadata["abort_reason"]
