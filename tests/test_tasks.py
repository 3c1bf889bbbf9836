import numpy as np
import pytest

from tether.errors import SimError
from tether.sim import tasks
from tether.sim.scene import BOTTOM_THICKNESS
from tether.tasks import PLAY_TASK_NAMES, TaskLibrary

TABLE_F = np.array([0.45, -0.2, 0.0])
TABLE_B = np.array([0.50, 0.0, 0.0])
SHELF_F = np.array([0.73, 0.10, 0.20])
SHELF_B = np.array([0.73, 0.30, 0.20])


def test_six_tasks_with_instructions():
    assert tasks.TASK_NAMES == (
        "pineapple-table-shelf",
        "pineapple-shelf-table",
        "pineapple-table-bowl",
        "pineapple-bowl-table",
        "bowl-table-shelf",
        "bowl-shelf-table",
    )
    assert all(t.instruction for t in tasks.TASKS.values())
    assert tasks.TASK_NAMES == PLAY_TASK_NAMES  # the sim implements the method's play tasks
    with pytest.raises(SimError, match="unknown task"):
        tasks.get_task("pineapple-floor")


@pytest.mark.parametrize(
    ("fruit", "bowl", "fruit_loc", "bowl_loc", "available"),
    [
        (TABLE_F, TABLE_B, "table", "table",
         {"pineapple-table-shelf", "pineapple-table-bowl", "bowl-table-shelf"}),
        (SHELF_F, TABLE_B, "shelf", "table", {"pineapple-shelf-table", "bowl-table-shelf"}),
        (TABLE_F, SHELF_B, "table", "shelf", {"pineapple-table-shelf", "bowl-shelf-table"}),
        (SHELF_F, SHELF_B, "shelf", "shelf", {"pineapple-shelf-table", "bowl-shelf-table"}),
        (TABLE_B + np.array([0, 0, BOTTOM_THICKNESS]), TABLE_B, "bowl", "table", {"pineapple-bowl-table"}),
    ],
)
def test_locations_and_preconditions(world, fruit, bowl, fruit_loc, bowl_loc, available):
    world.reset({"pineapple": (fruit, 0.3), "bowl": (bowl, 0.0)})
    assert tasks.location(world, "pineapple") == fruit_loc
    assert tasks.location(world, "bowl") == bowl_loc
    locations = world.truth.role_locations()
    assert locations == {"fruit": fruit_loc, "container": bowl_loc}
    assert set(TaskLibrary.default().available(locations)) == available  # every state leaves a next task
    poses = world.object_poses()
    assert all(tasks.is_upright(p) for p in poses.values())
    assert not any(tasks.fell_off(world, n) for n in poses)
    assert tasks.needs_intervention(world) is None


def test_success_requires_target_and_undisturbed_others(world):
    world.reset({"pineapple": (TABLE_F, 0.0), "bowl": (TABLE_B, 0.0)})
    start = world.object_poses()
    assert not tasks.evaluate(world, "pineapple-table-shelf", start)[0]
    world.reset({"pineapple": (SHELF_F, 0.0), "bowl": (TABLE_B, 0.0)})
    ok, reason = tasks.evaluate(world, "pineapple-table-shelf", start)
    assert ok, reason
    world.reset({"pineapple": (SHELF_F, 0.0), "bowl": (TABLE_B + np.array([0.0, -0.12, 0.0]), 0.0)})
    ok, reason = tasks.evaluate(world, "pineapple-table-shelf", start)
    assert not ok and "bowl was disturbed" in reason


def test_container_tasks_need_an_upright_bowl(world):
    world.reset({"pineapple": (TABLE_F, 0.0), "bowl": (TABLE_B, 0.0)})
    start = world.object_poses()
    world.reset({"pineapple": (TABLE_F, 0.0), "bowl": (SHELF_B, 0.0)})
    assert tasks.evaluate(world, "bowl-table-shelf", start)[0]
    flipped = np.array([0.0, 1.0, 0.0, 0.0])  # upside down
    world.set_object_pose("bowl", SHELF_B + np.array([0, 0, 0.07]), quat=flipped)
    world.step(world.hold_action())
    assert not tasks.evaluate(world, "bowl-table-shelf", start)[0]
    assert "not upright" in tasks.needs_intervention(world)


def test_fallen_object_needs_intervention(world):
    world.reset({"pineapple": (np.array([0.4, 0.9, -0.7]), 0.0), "bowl": (TABLE_B, 0.0)},
                settle=False)
    assert tasks.location(world, "pineapple") == "fallen"
    assert "fell off the table" in tasks.needs_intervention(world)


def test_lying_fruit_needs_intervention(world):
    world.reset({"pineapple": (TABLE_F, 0.0), "bowl": (TABLE_B, 0.0)})
    assert not tasks.lying(world, "pineapple")
    side = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])  # a quarter turn about x
    world.set_object_pose("pineapple", TABLE_F + np.array([0, 0, 0.03]), quat=side)
    for _ in range(5):
        world.step(world.hold_action())
    assert tasks.location(world, "pineapple") == "table"
    assert tasks.lying(world, "pineapple")
    assert "lying on its side" in tasks.needs_intervention(world)


def test_object_out_of_reach_needs_intervention(world):
    far = np.array([0.05, -0.55, 0.0])  # on the table, beside the robot's base
    world.reset({"pineapple": (TABLE_F, 0.0), "bowl": (far, 0.0)})
    assert tasks.location(world, "bowl") == "table"
    assert tasks.out_of_reach(world, "bowl") and not tasks.out_of_reach(world, "pineapple")
    assert "bowl is out of reach" in tasks.needs_intervention(world)


def test_fruit_lying_in_the_bowl_needs_intervention(world):
    world.reset({"pineapple": (TABLE_F, 0.0), "bowl": (TABLE_B, 0.0)})
    side = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])
    world.set_object_pose("pineapple", TABLE_B + np.array([0.0, 0.035, 0.04]), quat=side)
    for _ in range(5):
        world.step(world.hold_action())
    assert tasks.location(world, "pineapple") == "bowl" and tasks.lying(world, "pineapple")
    assert "lying on its side" in tasks.needs_intervention(world)
