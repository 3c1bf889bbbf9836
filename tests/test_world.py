import numpy as np
import pytest

from tether.errors import SimError
from tether.geometry import pixel_rays, project, triangulate_midpoint
from tether.sim.layout import sample_layout
from tether.sim.world import SimWorld


@pytest.fixture(scope="module")
def world():
    w = SimWorld()
    yield w
    w.close()


def test_renders_every_camera_at_its_size(world):
    world.reset(sample_layout(world, np.random.default_rng(0)))
    imgs = world.render()
    for cam, img in imgs.items():
        c = world.config.cameras[cam]
        assert img.shape == (c.height, c.width, 3) and img.dtype == np.uint8
        assert img.std() > 10  # textured, not blank


@pytest.mark.parametrize("cam", ["left", "right"])
def test_calibration_agrees_with_renderer_depth(world, cam):
    """Rays through table pixels must hit the table (z = 0) where the renderer's depth says."""
    world.reset(sample_layout(world, np.random.default_rng(1)))
    calib = world.calibration(cam)
    depth = world.render_depth(cam)
    seg = world.render_segmentation(cam)
    table = world.model.geom("table").id
    v, u = np.nonzero(seg == table)
    pick = np.random.default_rng(0).choice(len(u), 400, replace=False)
    px = np.c_[u[pick], v[pick]].astype(float)
    o, d = pixel_rays(calib, px)
    s = -o[:, 2] / d[:, 2]  # ray parameter at z = 0
    hit = o + s[:, None] * d
    z_cam = (hit - calib.center) @ calib.world_from_camera[:3, 2]
    err = np.abs(z_cam - depth[v[pick], u[pick]])
    assert np.median(err) < 0.002
    # reprojection of the hit points is exact to well under half a pixel
    uv, _ = project(calib, hit)
    assert np.abs(uv - px).max() < 0.5


def test_two_view_triangulation_of_table_points(world):
    left, right = world.calibration("left"), world.calibration("right")
    pts = np.array([[0.45, -0.1, 0.0], [0.55, 0.05, 0.0], [0.72, 0.2, 0.2]])
    q, gap = triangulate_midpoint(left, project(left, pts)[0], right, project(right, pts)[0])
    assert np.abs(q - pts).max() < 0.002 and gap.max() < 1e-6


def test_tracking_error_at_rest_under_3mm(world):
    world.reset(sample_layout(world, np.random.default_rng(2)))
    p, q = world.tcp_pose()
    target = p + np.array([0.08, -0.05, -0.15])
    for _ in range(30):
        world.step(np.r_[target, q, 0.0])
    assert np.linalg.norm(world.tcp_pose()[0] - target) < 0.003


def test_seeded_layouts_are_deterministic(world):
    a = sample_layout(world, np.random.default_rng(5), "pineapple-table-bowl")
    b = sample_layout(world, np.random.default_rng(5), "pineapple-table-bowl")
    assert all(np.allclose(a[k][0], b[k][0]) and a[k][1] == b[k][1] for k in a)
    c = sample_layout(world, np.random.default_rng(6), "pineapple-table-bowl")
    assert not np.allclose(a["pineapple"][0], c["pineapple"][0])


def test_bad_actions_are_rejected(world):
    with pytest.raises(SimError, match="8 values"):
        world.step(np.zeros(7))
    with pytest.raises(SimError, match="NaN"):
        world.step(np.r_[np.full(3, np.nan), 1, 0, 0, 0, 0])
    with pytest.raises(SimError, match="unknown object"):
        world.object_pose("banana")


@pytest.mark.parametrize("variant", ["apple", "strawberry", "basket", "cup"])
def test_variants_build(variant):
    with SimWorld(variant=variant, cameras=["left"]) as w:
        assert variant in (w.fruit, w.container)
        w.reset(sample_layout(w, np.random.default_rng(0), "pineapple-table-bowl"))
        assert w.render()["left"].shape == (480, 640, 3)


def test_distractors_are_placed_on_the_table():
    from dataclasses import replace

    from tether.sim import tasks
    from tether.sim.config import load_config

    cfg = replace(load_config(), distractors=2)
    with SimWorld(cfg, cameras=["left"]) as w:
        assert len(w.distractor_names) == 2
        w.reset(sample_layout(w, np.random.default_rng(0), "pineapple-table-bowl"))
        state = tasks.scene_state(w)
        assert all(state.locations[n] == "table" for n in w.distractor_names)
        assert tasks.precondition(w, "pineapple-table-bowl")


def test_reset_robot_then_hold_keeps_the_arm_at_home(world):
    """Play resets only the robot between attempts; holding afterwards must not drift back."""
    from tether.sim import robot

    p, q = world.tcp_pose()
    for _ in range(10):
        world.step(np.r_[p + np.array([0.1, -0.15, -0.1]), q, 0.0])
    world.reset_robot()
    home_tcp, _ = world.tcp_pose()
    for _ in range(5):
        world.step(world.hold_action())
    assert np.abs(world.joint_positions() - robot.HOME_QPOS).max() < 0.05
    assert np.linalg.norm(world.tcp_pose()[0] - home_tcp) < 0.01
