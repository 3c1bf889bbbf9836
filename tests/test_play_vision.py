"""The vision planner, judge and detector decide from scene estimates (made up here, no sim)."""

import numpy as np
import pytest

from tether.interfaces import JudgeContext, PlannerError
from tether.perception.estimator import ObjectEstimate, SceneEstimate
from tether.play.record import AttemptRecord, PlanStep
from tether.play.vision import VisionDetector, VisionJudge, _read_state
from tether.tasks import TaskLibrary
from tether.world import Observation, RobotState

LIB = TaskLibrary.default()


def _obj(role, location, xy=(0.5, 0.0), upright=True, on_table=True, in_reach=True, visible=True):
    pos = None if not visible else (xy[0], xy[1], 0.0)
    return ObjectEstimate(role, visible, {}, pos, 0.1 if visible else None, 0.09, 0.03, location, upright,
                          on_table, in_reach)


def _scene(fid, fruit, container):
    return SceneEstimate(fid, {"fruit": fruit, "container": container})


class FakeEstimator:
    def __init__(self, scenes):
        self.scenes = {s.frame_id: s for s in scenes}

    def estimate(self, obs):
        return self.scenes[obs.frame_id]

    def locations(self, obs):
        return self.estimate(obs).locations


def _obs(fid):
    robot = RobotState(np.zeros(3), np.array([1.0, 0, 0, 0]), 0.08, False, np.zeros(7))
    return Observation({}, {}, robot, 0.0, fid)


def test_judge_wants_the_target_reached_and_nothing_else_moved():
    table = _obj("container", "table", (0.45, -0.25))
    est = FakeEstimator([
        _scene("b", _obj("fruit", "table"), table),
        _scene("ok", _obj("fruit", "bowl", (0.45, -0.25)), table),
        _scene("short", _obj("fruit", "table", (0.47, -0.2)), table),
        _scene("pushed", _obj("fruit", "bowl", (0.45, -0.15)), _obj("container", "table", (0.45, -0.15))),
    ])
    judge = VisionJudge(est)
    ctx = JudgeContext(LIB.get("pineapple-table-bowl"))
    assert not judge.privileged and not judge.asynchronous
    assert judge.judge(_obs("b"), _obs("ok"), ctx).success
    v = judge.judge(_obs("b"), _obs("short"), ctx)
    assert not v.success and "not bowl" in v.reasoning
    v = judge.judge(_obs("b"), _obs("pushed"), ctx)
    assert not v.success and "container moved 0.100 m" in v.reasoning


def test_judge_fails_a_container_that_ends_tipped():
    est = FakeEstimator([
        _scene("b", _obj("fruit", "table", (0.5, 0.0)), _obj("container", "table", (0.45, -0.25))),
        _scene("a", _obj("fruit", "table", (0.5, 0.0)),
               _obj("container", "shelf", (0.7, 0.3), upright=False)),
    ])
    v = VisionJudge(est).judge(_obs("b"), _obs("a"), JudgeContext(LIB.get("bowl-table-shelf")))
    assert not v.success and "not upright" in v.reasoning


@pytest.mark.parametrize(("fruit", "container", "cause"), [
    (_obj("fruit", "fallen", visible=False, on_table=False), _obj("container", "table"), "fruit fell off"),
    (_obj("fruit", "table"), _obj("container", "table", upright=False), "container is not upright"),
    (_obj("fruit", "bowl", upright=False), _obj("container", "table"), "lying on its side"),
    (_obj("fruit", "table", in_reach=False), _obj("container", "table"), "fruit is out of reach"),
    (_obj("fruit", "bowl"), _obj("container", "shelf"), "no task of the library"),
    (_obj("fruit", "table"), _obj("container", "table"), None),
])
def test_detector_names_what_no_task_can_fix(fruit, container, cause):
    det = VisionDetector(FakeEstimator([_scene("x", fruit, container)]), LIB)
    found = det.detect(_obs("x"), [], progress=False)
    assert (found is None) if cause is None else (cause in found)


def test_detector_sees_no_progress_from_its_own_estimates():
    still = _scene("now", _obj("fruit", "table"), _obj("container", "table", (0.45, -0.25)))
    seen = {r: {"position": list(o.position), "location": o.location} for r, o in still.objects.items()}

    def rec(i, success=False):
        return AttemptRecord(i, PlanStep("t", ("t",), "vision", False), None, None, None, "vision", False,
                             seen=seen)

    det = VisionDetector(FakeEstimator([still]), LIB)
    assert "no progress" in det.detect(_obs("now"), [rec(i) for i in range(7)], progress=False)
    assert det.detect(_obs("now"), [rec(i) for i in range(6)], progress=False) is None  # too early
    assert det.detect(_obs("now"), [rec(i) for i in range(7)], progress=True) is None


def test_planner_refuses_a_scene_it_cannot_read():
    est = FakeEstimator([_scene("x", _obj("fruit", "unknown"), _obj("container", "table"))])
    with pytest.raises(PlannerError, match="not clear from the views: fruit unknown"):
        _read_state(est)(_obs("x"))
