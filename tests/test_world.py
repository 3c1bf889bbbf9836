import numpy as np
import pytest

from tether.errors import SimError
from tether.geometry import pixel_rays, project, triangulate_midpoint
from tether.sim.layout import sample_layout
from tether.sim.world import SimWorld


def test_renders_every_camera_at_its_size(camera_world):
    camera_world.reset(sample_layout(camera_world, np.random.default_rng(0)))
    imgs = camera_world.render()
    for cam, img in imgs.items():
        c = camera_world.config.cameras[cam]
        assert img.shape == (c.height, c.width, 3) and img.dtype == np.uint8
        assert img.std() > 10  # textured, not blank


@pytest.mark.parametrize("cam", ["left", "right"])
def test_calibration_agrees_with_renderer_depth(camera_world, cam):
    """Rays through table pixels must hit the table (z = 0) where the renderer's depth says."""
    camera_world.reset(sample_layout(camera_world, np.random.default_rng(1)))
    calib = camera_world.calibration(cam)
    depth = camera_world.render_depth(cam)
    seg = camera_world.render_segmentation(cam)
    table = camera_world.model.geom("table").id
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


def test_two_view_triangulation_of_table_points(camera_world):
    left, right = camera_world.calibration("left"), camera_world.calibration("right")
    pts = np.array([[0.45, -0.1, 0.0], [0.55, 0.05, 0.0], [0.72, 0.2, 0.2]])
    q, gap = triangulate_midpoint(left, project(left, pts)[0], right, project(right, pts)[0])
    assert np.abs(q - pts).max() < 0.002 and gap.max() < 1e-6


def test_tracking_error_at_rest_under_3mm(camera_world):
    camera_world.reset(sample_layout(camera_world, np.random.default_rng(2)))
    p, q = camera_world.tcp_pose()
    target = p + np.array([0.08, -0.05, -0.15])
    for _ in range(30):
        camera_world.step(np.r_[target, q, 0.0])
    assert np.linalg.norm(camera_world.tcp_pose()[0] - target) < 0.003


def test_seeded_layouts_are_deterministic(camera_world):
    a = sample_layout(camera_world, np.random.default_rng(5), "pineapple-table-bowl")
    b = sample_layout(camera_world, np.random.default_rng(5), "pineapple-table-bowl")
    assert all(np.allclose(a[k][0], b[k][0]) and a[k][1] == b[k][1] for k in a)
    c = sample_layout(camera_world, np.random.default_rng(6), "pineapple-table-bowl")
    assert not np.allclose(a["pineapple"][0], c["pineapple"][0])


def test_bad_actions_are_rejected(camera_world):
    with pytest.raises(SimError, match="8 values"):
        camera_world.step(np.zeros(7))
    with pytest.raises(SimError, match="NaN"):
        camera_world.step(np.r_[np.full(3, np.nan), 1, 0, 0, 0, 0])
    with pytest.raises(SimError, match="unknown object"):
        camera_world.object_pose("banana")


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
    from tether.tasks import TaskLibrary

    cfg = replace(load_config(), distractors=2)
    with SimWorld(cfg, cameras=["left"]) as w:
        assert len(w.distractor_names) == 2
        w.reset(sample_layout(w, np.random.default_rng(0), "pineapple-table-bowl"))
        assert all(tasks.location(w, n) == "table" for n in w.distractor_names)
        assert TaskLibrary.default().applicable("pineapple-table-bowl", w.truth.role_locations())


def test_reset_robot_then_hold_keeps_the_arm_at_home(camera_world):
    """Play resets only the robot between attempts; holding afterwards must not drift back."""
    from tether.sim import robot

    p, q = camera_world.tcp_pose()
    for _ in range(10):
        camera_world.step(np.r_[p + np.array([0.1, -0.15, -0.1]), q, 0.0])
    camera_world.reset_robot()
    home_tcp, _ = camera_world.tcp_pose()
    for _ in range(5):
        camera_world.step(camera_world.hold_action())
    assert np.abs(camera_world.joint_positions() - robot.HOME_QPOS).max() < 0.05
    assert np.linalg.norm(camera_world.tcp_pose()[0] - home_tcp) < 0.01


def test_sim_world_is_a_world_whose_observations_hold_no_simulator_state(camera_world):
    from dataclasses import fields

    from tether.world import Observation, RobotState, World

    assert isinstance(camera_world, World)
    camera_world.reset(sample_layout(camera_world, np.random.default_rng(1), "pineapple-table-bowl"))
    obs = camera_world.observe()
    assert {f.name for f in fields(Observation)} == {"images", "calibrations", "robot", "timestamp",
                                                     "frame_id"}
    assert {f.name for f in fields(RobotState)} == {"tcp_position", "tcp_quat", "gripper_width",
                                                    "gripper_closed", "joint_positions"}
    assert set(obs.images) == set(camera_world.cameras) == {"left", "right", "wrist"}
    assert obs.robot.vector().shape == (15,)
    assert camera_world.observe().frame_id != obs.frame_id
    # the truth handle still knows what the simulator saw at that observation
    scene = camera_world.truth.scene_at(obs.frame_id)
    assert set(scene.objects) == {"pineapple", "bowl"} and scene.roles["fruit"] == "pineapple"


def test_execute_refuses_a_plan_outside_the_workspace_before_moving(camera_world):
    q0 = camera_world.joint_positions()
    p, q = camera_world.tcp_pose()
    plan = np.array([np.r_[p, q, 0.0], np.r_[p + [0.0, 0.0, 2.0], q, 0.0]])
    out = camera_world.execute(plan)
    assert out.aborted and out.steps == 0 and "outside the workspace" in out.reason
    assert np.allclose(camera_world.joint_positions(), q0)


def test_go_home_moves_the_arm_through_control_and_takes_time(camera_world):
    from tether.sim import robot

    camera_world.reset_robot()
    p, q = camera_world.tcp_pose()
    for _ in range(15):
        camera_world.step(np.r_[p + np.array([0.1, -0.15, -0.1]), q, 1.0])
    assert np.abs(camera_world.joint_positions() - robot.HOME_QPOS).max() > 0.1
    t0 = camera_world.data.time
    out = camera_world.go_home()
    assert out.steps > 10 and out.seconds == pytest.approx(camera_world.data.time - t0, abs=1e-6)
    assert np.abs(camera_world.joint_positions() - robot.HOME_QPOS).max() < 0.02
    assert not camera_world.gripper_closed
    home = camera_world.tcp_pose()[0]
    for _ in range(5):  # holding afterwards stays home
        camera_world.step(camera_world.hold_action())
    assert np.linalg.norm(camera_world.tcp_pose()[0] - home) < 0.005


def test_camera_sensor_adds_the_configured_noise_and_is_reproducible(camera_world):
    """Frames = round(gain * render + N(0, read_noise)); one seed gives the same frames, rendered
    into given arrays or new ones."""
    import dataclasses

    w = camera_world
    cam = "left"
    c = w.config.cameras[cam]
    assert c.read_noise > 0 and c.gain_jitter > 0
    clean = dataclasses.replace(c, read_noise=0.0, gain_jitter=0.0)
    w.seed_noise(5)  # the same light drift as below (it is drawn when seeding)
    w.config.cameras[cam] = clean
    try:
        ref = w.render([cam])[cam].astype(float)
    finally:
        w.config.cameras[cam] = c
    w.seed_noise(5)
    a = w.render([cam])[cam]
    w.seed_noise(5)
    out = {cam: np.zeros_like(a)}
    b = w.render([cam], out=out)[cam]
    assert b is out[cam] and np.array_equal(a, b)
    mid = (ref > 20) & (ref < 235)  # away from saturation
    resid = a.astype(float)[mid] - ref[mid]
    gain = np.median(a.astype(float)[mid] / np.maximum(ref[mid], 1))
    assert abs(gain - 1.0) < 3 * c.gain_jitter + 0.01
    noise = a.astype(float)[mid] - gain * ref[mid]
    assert abs(noise.std() - c.read_noise) < 0.25 * c.read_noise, (noise.std(), resid.std())
    w.seed_noise(6)
    assert not np.array_equal(w.render([cam])[cam], a)


def test_the_light_drifts_between_episodes_not_between_pieces_of_one(camera_world):
    """A closed-loop policy executes many pieces: they keep the episode's light, which the first
    execute after a reset, a trip home or a reseed draws anew."""
    w = camera_world
    w.seed_noise(3)
    w.reset({})

    def light():
        return w.model.light_diffuse.copy(), w.model.light_dir.copy()

    hold = w.hold_action()[None]
    w.execute(hold)
    first = light()
    w.execute(hold)
    assert all(np.array_equal(a, b) for a, b in zip(first, light(), strict=True))
    w.go_home()
    w.execute(w.hold_action()[None])
    assert not np.array_equal(first[0], light()[0])


def test_render_refuses_an_out_array_it_cannot_write_into(camera_world):
    """A strided or mis-shaped destination would silently receive nothing: it is an error."""
    w = camera_world
    h, wd = w.config.cameras["left"].height, w.config.cameras["left"].width
    strided = np.zeros((h, wd * 2, 3), np.uint8)[:, ::2]
    with pytest.raises(SimError, match="C-contiguous uint8"):
        w.render(["left"], out={"left": strided})
    with pytest.raises(SimError, match="shape"):
        w.render(["left"], out={"left": np.zeros((h, wd + 2, 3), np.uint8)})


def test_curved_primitives_are_drawn_finer_than_a_pixel_at_the_cameras_resolution(camera_world):
    from tether.sim.scene import RENDER_SLICES, RENDER_STACKS

    q = camera_world.model.vis.quality
    assert (q.numslices, q.numstacks) == (RENDER_SLICES, RENDER_STACKS)
    # a silhouette's largest gap to the true circle, r (1 - cos(pi / slices)), stays under a pixel
    # for objects of up to 50 px radius (all of them, at 640x480)
    assert 50 * (1 - np.cos(np.pi / q.numslices)) < 1.0
