import numpy as np
import pytest

from tether.sim import tasks
from tether.sim.expert import ScriptedExpert
from tether.sim.layout import sample_layout
from tether.tasks import TaskLibrary


@pytest.mark.parametrize("task", tasks.TASK_NAMES)
def test_expert_solves_each_task(world, task):
    wins = 0
    for seed in range(3):
        rng = np.random.default_rng(seed)
        world.reset(sample_layout(world, rng, task))
        assert TaskLibrary.default().applicable(task, world.truth.role_locations())
        plan = ScriptedExpert(world, rng).plan(task)
        assert plan.shape[1] == 8 and np.all(np.isfinite(plan))
        start = world.truth.snapshot()
        out = world.execute(plan)
        assert out.completed and out.episode is None and out.steps == len(plan)
        wins += world.truth.evaluate(task, start).success
    assert wins == 3


def test_expert_demos_vary_and_are_seeded(world):
    def plan(seed):
        rng = np.random.default_rng(seed)
        world.reset(sample_layout(world, rng, "pineapple-table-bowl"))
        return ScriptedExpert(world, rng).plan("pineapple-table-bowl")

    a, b, c = plan(3), plan(3), plan(4)
    assert np.array_equal(a, b)
    assert a.shape != c.shape or not np.allclose(a, c)
    toggles = np.flatnonzero(np.diff(a[:, 7]) != 0)
    assert len(toggles) == 2  # one grasp, one release
