"""Challenge predicates on hand-placed states (success and every failure reason), the scenes'
resets, and the sponge's mark erasure (sustained pressing, not resting)."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from tether.errors import SimError
from tether.rotations import axis_angle_quat, quat_multiply, yaw_quat
from tether.sim.challenge import CHALLENGE_TASK_NAMES
from tether.sim.challenge.config import scene_for
from tether.sim.challenge.scene import arm_z, free_bodies
from tether.sim.challenge.tasks import world_point
from tether.sim.world import SimWorld

_WORLDS: dict[str, SimWorld] = {}


def scene(task: str) -> SimWorld:
    """One camera-less world per challenge scene, reset to seed 0 for each test."""
    if task not in _WORLDS:
        _WORLDS[task] = SimWorld(scene_for(task), render=False, cameras=[])
    w = _WORLDS[task]
    w.truth.reset_scene(np.random.default_rng(0), task)
    return w


def teardown_module() -> None:
    for w in _WORLDS.values():
        w.close()
    _WORLDS.clear()


def outcome(w: SimWorld, task: str, start: str):
    mujoco.mj_forward(w.model, w.data)
    return w.truth.evaluate(task, start)


@pytest.mark.parametrize("task", CHALLENGE_TASK_NAMES)
def test_reset_places_bodies_in_their_regions_at_rest(task: str) -> None:
    w = scene(task)
    assert w.challenge is not None
    for name in free_bodies(w.challenge.part):
        assert name in w.object_names
        assert w.object_speed(name) < 0.02, name
    f = w.challenge.part.fixtures
    body, pl = {"open-cabinet": ("cabinet", "placement"), "hang-tape": ("hook", "hook"),
                "insert-pod": ("machine", "machine"), "wipe-board": ("board", "board")}[task]
    x, y, _ = w.object_pose(body).position
    reg = getattr(f, pl)
    assert reg.x[0] - 0.005 < x < reg.x[1] + 0.005 and reg.y[0] - 0.005 < y < reg.y[1] + 0.005
    # the play objects wait on the shelf
    assert abs(w.object_pose(w.fruit).position[2] - w.config.shelf.middle_z) < 0.02
    assert not w.truth.evaluate(task, w.truth.snapshot()).success  # nothing done yet


def test_play_world_refuses_a_challenge_task(world: SimWorld) -> None:
    with pytest.raises(SimError, match="needs its challenge scene"):
        world.truth.evaluate("open-cabinet", world.truth.snapshot())


def test_cabinet_predicate() -> None:
    w = scene("open-cabinet")
    start = w.truth.snapshot()
    hinge = w.model.joint("cabinet_hinge").qposadr[0]
    w.data.qpos[hinge] = np.deg2rad(30)
    assert outcome(w, "open-cabinet", start).reason == "door opened 30 deg, needs 60"
    w.data.qpos[hinge] = np.deg2rad(70)
    assert outcome(w, "open-cabinet", start).success
    p = w.object_pose("cabinet")
    w.set_object_pose("cabinet", p.position + [0.05, 0, 0], quat=p.quat)
    assert "cabinet was shoved" in outcome(w, "open-cabinet", start).reason
    w.set_object_pose("cabinet", p.position, quat=p.quat)
    f = w.object_pose(w.fruit)
    w.set_object_pose(w.fruit, f.position + [0, 0.1, 0], quat=f.quat)
    assert "pineapple was disturbed" in outcome(w, "open-cabinet", start).reason


def _hang_pose(w: SimWorld) -> tuple[np.ndarray, float]:
    c = w.challenge.part.fixtures  # type: ignore[union-attr]
    hook = w.object_pose("hook")
    mid = c.arm_length / 2
    return world_point(hook, [-mid, 0, arm_z(c, mid) + c.arm_radius - c.inner_radius]), hook.yaw


def test_tape_predicate_and_a_roll_really_hangs() -> None:
    w = scene("hang-tape")
    start = w.truth.snapshot()
    assert "down on the table or its holder" in outcome(w, "hang-tape", start).reason
    pos, yaw = _hang_pose(w)
    w.set_object_pose("tape", pos + [0, 0, 0.002], yaw)
    assert outcome(w, "hang-tape", start).success
    w.settle()  # physics: it stays on the arm
    assert outcome(w, "hang-tape", start).success
    hook = w.object_pose("hook")
    w.set_object_pose("tape", world_point(hook, [-0.10, 0, 0.18]), yaw)
    assert "not on the hook" in outcome(w, "hang-tape", start).reason
    w.set_object_pose("tape", world_point(hook, [-0.016, 0.05, 0.17]), yaw)
    assert "centre is" in outcome(w, "hang-tape", start).reason


def _seat(w: SimWorld) -> np.ndarray:
    c = w.challenge.part.fixtures  # type: ignore[union-attr]
    m = w.object_pose("machine")
    return world_point(m, [c.compartment_x, 0, c.machine_size[2]])


def test_pod_predicate() -> None:
    w = scene("insert-pod")
    c = w.challenge.part.fixtures  # type: ignore[union-attr]
    start = w.truth.snapshot()
    assert "missed the compartment" in outcome(w, "insert-pod", start).reason
    assert "on the table" in outcome(w, "insert-pod", start).reason
    yaw = w.object_pose("machine").yaw
    w.set_object_pose("pod", _seat(w) + [0, 0, 0.001], yaw)
    assert outcome(w, "insert-pod", start).success
    w.settle()
    assert outcome(w, "insert-pod", start).success
    w.set_object_pose("pod", _seat(w) + [0, 0, c.depth], yaw)  # resting on the rim
    assert "not seated" in outcome(w, "insert-pod", start).reason
    tilt = quat_multiply(yaw_quat(yaw), axis_angle_quat([1, 0, 0], np.deg2rad(30)))
    w.set_object_pose("pod", _seat(w) + [0, 0, 0.001], quat=tilt)
    assert "tilted 30 deg" in outcome(w, "insert-pod", start).reason


def test_wipe_predicate_counts_erased_marks() -> None:
    w = scene("wipe-board")
    rt = w.challenge
    assert rt is not None and rt.wipe is not None
    start = w.truth.snapshot()
    assert outcome(w, "wipe-board", start).reason.startswith("wiped 0/24 marks (0%, needs 75%)")
    rt.contact_time[:17] = rt.wipe.erase_seconds
    assert "wiped 17/24" in outcome(w, "wipe-board", start).reason
    rt.contact_time[:18] = rt.wipe.erase_seconds
    assert outcome(w, "wipe-board", start).success
    b = w.object_pose("board")
    w.set_object_pose("board", b.position + [0.05, 0, 0], quat=b.quat)
    assert "board was shoved" in outcome(w, "wipe-board", start).reason
    w.truth.reset_scene(np.random.default_rng(0), "wipe-board")
    assert not rt.erased.any()  # a reset brings the marks back


def _sponge_on_marks(w: SimWorld) -> None:
    rt = w.challenge
    assert rt is not None and rt.wipe is not None
    b = w.object_pose("board")
    centre = rt.layout[0]  # over the first mark
    top = w.challenge.wipe.board_size[2]  # type: ignore[union-attr]
    w.set_object_pose("sponge", world_point(b, [centre[0], centre[1], top + 0.001]), b.yaw)
    mujoco.mj_forward(w.model, w.data)


def test_a_resting_sponge_erases_nothing() -> None:
    w = scene("wipe-board")
    _sponge_on_marks(w)
    assert w.challenge is not None and w.challenge.marks_under_sponge().any()
    for _ in range(15):  # one second
        w.step(w.hold_action())
    assert 0.0 < w.challenge.pressing_force() < w.challenge.wipe.min_force  # type: ignore[union-attr]
    assert not w.challenge.erased.any()


def test_sustained_pressing_erases_the_marks_under_the_sponge() -> None:
    cfg = scene_for("wipe-board")
    part = cfg.challenge
    assert part is not None
    light = replace(cfg, challenge=replace(part, fixtures=replace(part.fixtures, min_force=0.05)))
    with SimWorld(light, render=False, cameras=[]) as w:
        w.truth.reset_scene(np.random.default_rng(0), "wipe-board")
        rt = w.challenge
        assert rt is not None
        _sponge_on_marks(w)
        under = rt.marks_under_sponge()
        w.step(w.hold_action())  # one step (1/15 s) is not yet sustained
        assert not rt.erased.any()
        for _ in range(10):
            w.step(w.hold_action())
        assert np.array_equal(rt.erased, under) and under.sum() < under.size
        assert np.all(w.model.geom_rgba[rt._marks[under], 3] == 0.0)
        assert np.all(w.model.geom_rgba[rt._marks[~under], 3] > 0.0)
