"""The method through a World that is not the simulator: a replay of recorded observations."""

from pathlib import Path

import numpy as np
import pytest

from tether.correspondence.registry import make_matcher
from tether.interfaces import PlanReply
from tether.play.config import PlayConfig
from tether.play.loop import PlayLoop
from tether.play.record import LOG_NAME, read_log
from tether.play.registry import PLANNERS
from tether.policies import PolicyConfig, TetherPolicy
from tether.recorded import RecordedWorld
from tether.summary import load_summaries
from tether.world import World, WorldError

TASK = "pineapple-table-bowl"
LIB = f"""
[tasks.{TASK}]
instruction = "pick up the pineapple from the table and place it in the bowl"
preconditions = {{ fruit = "table", container = "table" }}
effects = {{ fruit = "bowl" }}
"""

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    from tether.sim.demos import record_demos  # the recording is made in sim; the test runs without it

    root = tmp_path_factory.mktemp("rec") / "demos"
    record_demos(TASK, 2, 3, root)
    return root


class FixedPlanner:
    """Plans the target itself: no scene reading at all (neither truth nor vision)."""

    name = "fixed"
    privileged = False

    def plan(self, observation, target, tasks):
        return PlanReply([target], "", [], self.name)


def test_a_replayed_world_is_a_world_and_refuses_what_a_world_refuses(demos):
    w = RecordedWorld(demos, 0)
    assert isinstance(w, World) and set(w.cameras) == {"left", "right", "wrist"}
    obs = w.observe()
    assert set(obs.calibrations) == set(obs.images) and obs.robot.vector().shape == (15,)
    assert w.observe().frame_id != obs.frame_id
    out = w.execute(np.tile([0.5, 0.0, 2.5, 0, 1, 0, 0, 0], (3, 1)))
    assert out.aborted and "outside the workspace" in out.reason
    with pytest.raises(WorldError, match="no episode 9"):
        RecordedWorld(demos, 9)


def test_policy_plans_from_a_replayed_world_with_sift(demos):
    world = RecordedWorld(demos, 1)
    summaries = load_summaries(demos, TASK)
    policy = TetherPolicy(summaries, make_matcher("sift"), PolicyConfig.for_world(world))
    assert not policy.privileged
    plan = policy.plan(world.observe())
    # the replayed scene is demo 1's own start: it is chosen and barely warped
    assert plan.source == 1
    assert np.allclose(plan.targets, summaries[1].waypoints, atol=0.02)


def test_one_play_attempt_through_a_replayed_world(demos, tmp_path):
    PLANNERS.register("fixed-test", lambda ctx: FixedPlanner(), overwrite=True)
    lib = tmp_path / "lib.toml"
    lib.write_text(LIB)
    cfg = PlayConfig(out=tmp_path / "play", attempts=1, planner="fixed-test", fallback_planner=None,
                     evaluator="correspondence", detector="none", correspondence="sift", demos=demos,
                     demos_per_task=2, library=lib)
    resets = []
    loop = PlayLoop(RecordedWorld(demos, 0), cfg, reset=lambda rng, cause: resets.append(cause))
    stats = loop.run()
    loop.close()
    rec = read_log(Path(cfg.out) / LOG_NAME)[0]
    assert stats.attempts == 1 and resets == ["start of play"]
    assert rec.executed and rec.act.correspondence == "sift" and not rec.privileged
    assert rec.judge.judge == "correspondence" and isinstance(rec.verdict, bool)
    assert rec.truth is None  # nobody knows the truth of a recording
