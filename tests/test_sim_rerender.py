"""Re-rendering a recorded episode: the same actions from the recorded start give the same states."""

from __future__ import annotations

import copy
import json

import pytest
from typer.testing import CliRunner

from tether.cli import app
from tether.data import EpisodeDataset
from tether.data.trajectories import dataset_trajectories
from tether.errors import SimError
from tether.sim.rerender import replay


@pytest.fixture(scope="module")
def demo(play_demos):
    """One scripted pineapple-table-bowl demo: a grasp, a carry and a placement."""
    demos, _ = play_demos
    return dataset_trajectories(demos, ["pineapple-table-bowl"])[0]


def test_a_scripted_demo_replays_to_its_recorded_states(camera_world, demo):
    r = replay(camera_world, demo.episode)
    assert r.kept and r.reason == "ok"
    assert r.tcp_error_m < 1e-4 and r.object_error_m < 1e-3
    assert r.predicates_success and r.episode.success == demo.episode.success
    ep = r.episode
    assert len(ep) == len(demo.episode)
    assert set(ep.frames) == set(camera_world.camera_names) and ep.frames["left"].shape[0] == len(ep)
    assert ep.metadata["rerendered"]["privileged"] is True
    assert ep.metadata["initial_objects"] == demo.episode.metadata["initial_objects"]


def test_a_start_that_is_not_the_recorded_one_is_left_out(camera_world, demo):
    ep = copy.deepcopy(demo.episode)
    ep.metadata["initial_objects"]["pineapple"]["position"][0] += 0.06  # the fruit 6 cm away
    r = replay(camera_world, ep)
    assert not r.kept and "elsewhere" in r.reason and r.object_error_m > 0.005


def test_an_episode_without_a_simulator_record_is_refused(camera_world, demo):
    ep = copy.deepcopy(demo.episode)
    del ep.metadata["initial_objects"]
    with pytest.raises(SimError, match="initial_objects"):
        replay(camera_world, ep)
    ep.metadata = {**demo.episode.metadata, "scene": "another-scene"}
    with pytest.raises(SimError, match="scene"):
        replay(camera_world, ep)


def test_the_cli_rebuilds_a_dataset_from_a_trajectory_file_and_resumes(play_demos, tmp_path):
    demos, _ = play_demos
    runner = CliRunner()
    traj = tmp_path / "t.npz"
    res = runner.invoke(app, ["demos", "trajectories", str(demos), "--out", str(traj),
                              "--task", "pineapple-table-bowl", "--successes-only"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "again"
    res = runner.invoke(app, ["sim", "rerender", str(traj), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["episodes"] == summary["kept"] == 2 and summary["privileged"] is True
    ds = EpisodeDataset.open(out)
    assert len(ds) == 2 and all(ds.read(i, False).task == "pineapple-table-bowl" for i in range(2))
    res = runner.invoke(app, ["sim", "rerender", str(traj), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout.strip().splitlines()[-1])["episodes"] == 0  # all there already
    assert len(EpisodeDataset.open(out)) == 2
