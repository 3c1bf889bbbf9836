"""Planning by search over the task library's preconditions and effects."""

import pytest

from tether.interfaces import PlannerError
from tether.play.planners import SearchPlanner, bfs_plan
from tether.tasks import TaskLibrary


def test_symbolic_plans_through_preconditions():
    lib = TaskLibrary.default()
    # the container must be emptied before it can move
    plan = bfs_plan(lib, {"fruit": "bowl", "container": "table"}, "bowl-table-shelf")
    assert plan == ["pineapple-bowl-table", "bowl-table-shelf"]
    # a target whose effect already holds is undone first
    plan = bfs_plan(lib, {"fruit": "shelf", "container": "table"}, "pineapple-table-shelf")
    assert plan == ["pineapple-shelf-table", "pineapple-table-shelf"]
    assert bfs_plan(lib, {"fruit": "table", "container": "table"}, "pineapple-table-bowl") == [
        "pineapple-table-bowl"
    ]
    with pytest.raises(PlannerError, match="not in the task library"):
        bfs_plan(lib, {"fruit": "table", "container": "table"}, "juggle")


def test_search_planner_labels_what_it_read():
    lib = TaskLibrary.default()
    specs = list(lib.specs.values())
    seen = []

    def read(obs):
        seen.append(obs)
        return {"fruit": "table", "container": "shelf"}

    reply = SearchPlanner(lib, read, name="symbolic", privileged=True).plan("obs", "bowl-shelf-table", specs)
    assert reply.privileged and reply.tasks == ["bowl-shelf-table"] and reply.backend == "symbolic"
    assert "privileged" in reply.scene_description and seen == ["obs"]
    reply = SearchPlanner(lib, read, name="vision", privileged=False).plan("obs", "bowl-shelf-table", specs)
    assert not reply.privileged and "privileged" not in reply.scene_description
