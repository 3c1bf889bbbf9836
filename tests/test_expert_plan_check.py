"""The scripted expert only hands out plans the world's IK can follow (see ``check_plan``)."""

import numpy as np
import pytest

from tether.sim.expert import ScriptedExpert, check_plan
from tether.sim.layout import sample_layout


@pytest.mark.parametrize(
    ("task", "seed"),
    [("bowl-table-shelf", 21), ("bowl-shelf-table", 24), ("pineapple-table-shelf", 3)],
)
def test_plan_passes_ik_check(world, task, seed):
    rng = np.random.default_rng(seed)
    world.reset(sample_layout(world, rng, task))
    plan = ScriptedExpert(world, rng).plan(task)
    check = check_plan(plan, world.joint_positions())
    assert check.ok, check
