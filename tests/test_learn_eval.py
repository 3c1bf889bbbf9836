"""One closed-loop Diffusion Policy rollout in the simulated world, scored by its predicates; trial
scenes that a training episode started from are refused."""

import json

import pytest

from learn_data import make_dataset, tiny_config, tiny_train
from tether.errors import TetherError
from tether.learn.train import train
from tether.sim.evaluation import trial_rng
from tether.sim.learn_eval import evaluate_checkpoint
from tether.sim.world import SimWorld

TASK = "pineapple-table-bowl"


def _checkpoint(root, metadata=None):
    data = make_dataset(root / "ds", episodes=2, extra=False, task=TASK, metadata=metadata)
    train([data], root / "ckpt", tiny_config(task=TASK), tiny_train(steps=2), show_progress=False)
    return root / "ckpt"


def test_one_closed_loop_rollout_in_sim(tmp_path):
    ckpt = _checkpoint(tmp_path)
    res = evaluate_checkpoint(ckpt, TASK, trials=1, seed=0, max_steps=16)
    (trial,) = res.results
    assert trial.steps == 16 and trial.chunks == 2 and trial.stopped == "step_limit"
    assert not trial.success and trial.reason  # an untrained policy does not move the pineapple to the bowl
    summary = res.summary()
    assert list(summary) == ["task", "policy", "checkpoint", "trials", "successes", "success_rate",
                             "mean_step_ms"]
    assert summary["policy"] == "diffusion" and summary["trials"] == 1 and summary["mean_step_ms"] > 0
    json.dumps(res.to_dict())
    with pytest.raises(TetherError, match="trained for 'pineapple-table-bowl', not 'bowl-table-shelf'"):
        evaluate_checkpoint(ckpt, "bowl-table-shelf", trials=1)


def test_a_trial_on_a_training_scene_is_refused(tmp_path):
    with SimWorld() as world:
        world.truth.reset_scene(trial_rng(0, 0), TASK)
        initial = world.truth.object_state()
    ckpt = _checkpoint(tmp_path, metadata={"initial_objects": initial})
    with pytest.raises(TetherError, match="starts from a training episode's scene"):
        evaluate_checkpoint(ckpt, TASK, trials=1, seed=0, max_steps=8)
