"""Closed-loop rollout through the World interface, against a stand-in world that is not the simulator."""

from collections.abc import Sequence

import numpy as np
import pytest

from learn_data import CAMERAS, HOME, QUAT, SIZE, make_dataset, render, tiny_config, tiny_train
from tether.episode import Episode
from tether.geometry import CameraCalibration, intrinsics_from_fovy, look_at
from tether.learn.predictor import ChunkPolicy
from tether.learn.rollout import rollout, rollout_video_frames
from tether.learn.train import train
from tether.world import Observation, Outcome, Recording, RobotState, Workspace, World

CALIB = {c: CameraCalibration(c, intrinsics_from_fovy(50, SIZE[1], SIZE[0]), look_at([0, 1, 1], [0.5, 0, 0]),
                              SIZE[1], SIZE[0]) for c in CAMERAS}


def observation(k: int, tcp=HOME) -> Observation:
    robot = RobotState(np.asarray(tcp, float), QUAT.copy(), 0.08, False, np.zeros(7))
    return Observation({c: render(HOME + [0.05, 0.05, -0.1], i) for i, c in enumerate(CAMERAS)}, CALIB,
                       robot, k / 15, f"obs-{k}")


class PointWorld:
    """The TCP goes where it is told; cameras show a fixed target. Enough to drive a rollout."""

    cameras = CAMERAS
    workspace = Workspace((0.3, -0.2, 0.1), (0.7, 0.2, 0.5))
    control_hz = 15.0

    def __init__(self, abort_after: int | None = None) -> None:
        self.tcp = HOME.copy()
        self.t = 0
        self.executed: list[np.ndarray] = []
        self.abort_after = abort_after

    def observe(self, cameras: Sequence[str] | None = None) -> Observation:
        return observation(self.t, self.tcp)

    def execute(self, actions, *, record: Recording | None = None, on_step=None) -> Outcome:
        a = np.asarray(actions, float)
        for row in a:
            self.executed.append(row)
            self.tcp = row[:3].copy()
            self.t += 1
            if self.abort_after is not None and self.t >= self.abort_after:
                return Outcome(None, len(a), len(a) / 15, aborted=True, reason="collision")
        ep = None
        if record is not None:
            n = len(a) + 1
            ep = Episode(record.task, record.instruction, 15,
                         {c: np.zeros((n, *SIZE, 3), np.uint8) for c in CAMERAS},
                         np.vstack([a, a[-1:]]), np.zeros((n, 15)), {}, False)
        return Outcome(ep, len(a), len(a) / 15)

    def go_home(self) -> Outcome:
        self.tcp = HOME.copy()
        return Outcome(None, 0, 0.0)

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    root = tmp_path_factory.mktemp("roll")
    data = make_dataset(root / "ds", episodes=2, extra=False)
    train([data], root / "ckpt", tiny_config(), tiny_train(steps=4), show_progress=False)
    return ChunkPolicy(root / "ckpt")


def test_receding_horizon_steps_and_looks(policy):
    world = PointWorld()
    assert isinstance(world, World)
    res = rollout(world, policy, max_steps=20)
    assert res.steps == 20 and res.chunks == 3 and res.stopped == "step_limit"  # 8 + 8 + 4
    assert len(res.inference_ms) == 3 and all(ms > 0 for ms in res.inference_ms)
    ex = np.array(world.executed)
    lo, hi = np.asarray(world.workspace.minimum), np.asarray(world.workspace.maximum)
    assert np.all((ex[:, :3] >= lo - 1e-12) & (ex[:, :3] <= hi + 1e-12))  # clipped into the box


def test_done_and_abort_stop_early(policy):
    res = rollout(PointWorld(), policy, max_steps=100, done=lambda: True)
    assert res.stopped == "done" and res.chunks == 1 and res.steps == 8
    res = rollout(PointWorld(abort_after=3), policy, max_steps=100)
    assert res.stopped == "aborted: collision"


def test_recorded_pieces_join_into_a_video(policy):
    res = rollout(PointWorld(), policy, max_steps=16, record=Recording("reach", "reach it"))
    frames = rollout_video_frames(res)
    assert len(res.episodes) == 4 and frames["left"].shape[0] == 17  # 16 steps + the final look
