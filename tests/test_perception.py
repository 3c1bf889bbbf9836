"""Scene-state estimation from the two noisy static views, scored against the simulator."""

import numpy as np
import pytest

from tether.geometry import project
from tether.perception.estimator import SceneEstimator
from tether.perception.masks import foreground
from tether.perception.viz import draw_estimate
from tether.sim.perception import cell_setup
from tether.sim.stuck import stuck_scene
from tether.sim.world import SimWorld
from tether.summary import DemoSummary
from tether.tasks import TaskLibrary

pytestmark = pytest.mark.slow
LIB = TaskLibrary.default()
CAMS = ("left", "right")


def _demo(w, task, seed, grasp):
    """A demo's first views with its grasp keypoint on the object the task moves (placed by hand)."""
    rng = np.random.default_rng(seed)
    w.truth.reset_scene(rng, task)
    obs = w.observe()
    name = w.fruit if LIB.get(task).role == "fruit" else w.container
    p = w.object_pose(name).position + grasp
    W = np.array([p, p + [0, 0, 0.1]])
    acts = np.zeros((5, 8))
    acts[:, 3] = 1
    acts[2:4, 7] = 1
    return DemoSummary(seed, task, {c: obs.images[c] for c in CAMS}, {c: obs.calibrations[c] for c in CAMS},
                       np.array([2, 4]), W, {c: project(obs.calibrations[c], W)[0] for c in CAMS}, acts)


@pytest.fixture(scope="module")
def seen():
    w = SimWorld()
    setup = cell_setup(w)
    demos = [_demo(w, "pineapple-table-bowl", s, np.array([0, 0, 0.045])) for s in range(3)]
    demos += [_demo(w, "bowl-table-shelf", 10 + s, np.array([0.085, 0, 0.05])) for s in range(3)]
    est = SceneEstimator.learn(setup, demos, LIB.specs)
    yield w, setup, est
    w.close()


def test_the_empty_cell_shows_nothing_in_front_of_it(seen):
    w, setup, _ = seen
    from tether.sim.perception import empty_cell_views

    again = empty_cell_views(w, CAMS, frames=1)  # a fresh noisy shot, light as it is now
    for c in CAMS:
        assert foreground(setup.backgrounds[c], again[c]).mean() < 1e-3


def test_learned_shapes_are_the_objects(seen):
    _, _, est = seen
    assert est.shapes["fruit"].tall and not est.shapes["container"].tall
    assert 0.06 < est.shapes["fruit"].height < 0.14 and 0.05 < est.shapes["container"].radius < 0.12


def test_play_states_are_seen_as_the_simulator_knows_them(seen):
    w, _, est = seen
    rng = np.random.default_rng(7)
    for task in (None, "pineapple-shelf-table", "pineapple-bowl-table", "bowl-shelf-table", None):
        w.truth.reset_scene(rng, task)
        w.relight()
        e = est.estimate(w.observe())
        truth = w.truth.role_state()
        for role, o in e.objects.items():
            assert o.location == truth[role]["location"], (task, role, o)
            assert o.upright and o.on_table and o.in_reach
            assert np.linalg.norm(np.subtract(o.position[:2], truth[role]["position"][:2])) < 0.03


@pytest.mark.parametrize(("kind", "role", "expect"), [
    ("fruit-lying-table", "fruit", {"upright": False, "location": "table"}),
    ("fruit-lying-bowl", "fruit", {"upright": False, "location": "bowl"}),
    ("container-upside-down", "container", {"upright": False}),
    ("fruit-off-table", "fruit", {"location": "fallen", "on_table": False}),
    ("container-out-of-reach", "container", {"in_reach": False}),
    ("fruit-out-of-reach", "fruit", {"in_reach": False, "location": "table"}),  # seen by one camera only
])
def test_stuck_states_are_seen(seen, kind, role, expect):
    w, _, est = seen
    stuck_scene(w, np.random.default_rng(3), kind)
    obs = w.observe()
    e = est.estimate(obs)
    o = e.objects[role]
    for k, v in expect.items():
        assert getattr(o, k) == v, (kind, o)
    pic = draw_estimate({c: obs.images[c] for c in CAMS}, obs.calibrations, e, est.last_masks)
    assert pic.shape == (480, 1280, 3)


def test_estimates_are_cached_by_observation(seen):
    w, _, est = seen
    obs = w.observe()
    assert est.estimate(obs) is est.estimate(obs)


def test_shade_gate_drops_light_drift_and_keeps_objects():
    from tether.perception.masks import ShadeGate, foreground

    rng = np.random.default_rng(0)
    h, w = 120, 160
    wall = np.full((h, w, 3), (150, 150, 160), np.float32)
    bg = np.clip(wall + rng.normal(0, 2, wall.shape), 0, 255).astype(np.uint8)
    # the light turned: the right third of the wall 20 % brighter (one gain cannot follow that)
    lit = wall.copy()
    lit[:, 2 * w // 3:] *= 1.2
    lit[40:70, 20:50] = (30, 60, 200)  # and a blue bowl stands on the left
    img = np.clip(lit + rng.normal(0, 2, lit.shape), 0, 255).astype(np.uint8)
    plain = foreground(bg, img, gate=None)
    gated = foreground(bg, img, gate=ShadeGate())
    assert plain[:, 2 * w // 3 + 5:].mean() > 0.5  # the plain test calls the brighter wall changed
    assert gated[:, 2 * w // 3 + 5:].mean() < 0.01  # the gate does not
    assert gated[45:65, 25:45].all()  # the object is kept whole


def test_shade_only_everywhere_equals_shade_only_where_asked():
    from tether.perception.masks import ShadeGate, shade_only

    rng = np.random.default_rng(1)
    bg = rng.integers(60, 200, (40, 50, 3), dtype=np.uint8)
    img = np.clip(bg * 1.1 + rng.normal(0, 3, bg.shape), 0, 255).astype(np.uint8)
    img[10:20, 10:20] = (20, 200, 30)  # a green object: not a change of brightness alone
    where = rng.random(bg.shape[:2]) < 0.3
    full = shade_only(bg, img, ShadeGate())
    part = shade_only(bg, img, ShadeGate(), where=where)
    assert np.array_equal(part, full & where)
    assert not full[12:18, 12:18].any() and full.mean() > 0.5
