"""The challenge experts: a demo that succeeds, styles that vary, plans the IK can follow."""

from __future__ import annotations

import numpy as np
import pytest

from tether.sim.challenge import CHALLENGE_TASK_NAMES
from tether.sim.challenge.config import scene_for
from tether.sim.challenge.tasks import held
from tether.sim.evaluation import trial_rng
from tether.sim.expert import ScriptedExpert
from tether.sim.world import SimWorld


@pytest.fixture(scope="module", params=CHALLENGE_TASK_NAMES)
def task_world(request):
    w = SimWorld(scene_for(request.param), render=False, cameras=[])
    yield request.param, w
    w.close()


def test_expert_succeeds(task_world) -> None:
    task, w = task_world
    rng = np.random.default_rng(3)
    w.truth.reset_scene(rng, task)
    start = w.truth.snapshot()
    expert = ScriptedExpert(w, rng)
    plan = expert.plan(task)
    assert expert.last_check is not None and expert.last_check.ok
    out = w.execute(plan)
    assert out.completed
    o = w.truth.evaluate(task, start)
    assert o.success, o.reason


def test_demos_vary_and_have_two_toggles(task_world) -> None:
    task, w = task_world
    plans = []
    for seed in (0, 1):
        rng = np.random.default_rng(seed)
        w.truth.reset_scene(np.random.default_rng(0), task)  # the same scene, another style
        plans.append(ScriptedExpert(w, rng).plan(task))
    a, b = plans
    assert len(a) != len(b) or not np.allclose(a, b)
    for p in plans:  # close once, open once: the two waypoints the policy warps
        g = p[:, 7] >= 0.5
        assert int(np.sum(g[1:] != g[:-1])) == 2
        assert not g[-1]


def test_tape_stays_in_the_pads_while_carried() -> None:
    """A scene where a 2-4 mm deep pinch let the roll slip out of the pads on the way to the hook
    (a policy-table trial scene of seed 5): the roll is held from the close to the open."""
    task = "hang-tape"
    with SimWorld(scene_for(task), render=False, cameras=[]) as w:
        rng = trial_rng(5, 0)
        w.truth.reset_scene(rng, task)
        start = w.truth.snapshot()
        plan = ScriptedExpert(w, rng).plan(task)
        closed = np.flatnonzero(plan[:, 7] >= 0.5)
        for t, a in enumerate(plan):
            w.step(a)
            if closed[0] + 10 <= t <= closed[-1]:
                assert held(w, "tape"), f"the roll slipped out at step {t}"
        o = w.truth.evaluate(task, start)
        assert o.success, o.reason


@pytest.mark.slow
@pytest.mark.parametrize("task", CHALLENGE_TASK_NAMES)
def test_expert_over_five_seeds(task: str) -> None:
    with SimWorld(scene_for(task), render=False, cameras=[]) as w:
        wins = 0
        for seed in range(10, 15):
            rng = np.random.default_rng(seed)
            w.truth.reset_scene(rng, task)
            start = w.truth.snapshot()
            w.execute(ScriptedExpert(w, rng).plan(task))
            wins += w.truth.evaluate(task, start).success
        assert wins == 5
