"""Hand check: insert-pod scenes (pod, compartment axis, machine yaw) beside the demos' waypoints;
run from the repo root after benchmarks/results/challenge/queue.sh recorded the demos."""
import numpy as np

from tether.sim.challenge.config import scene_for
from tether.sim.challenge.tasks import world_point
from tether.sim.demos import attempt_seed
from tether.sim.evaluation import trial_rng
from tether.sim.world import SimWorld
from tether.summary import load_summaries

task = "insert-pod"
w = SimWorld(scene_for(task), render=False, cameras=[])
c = w.challenge.part.fixtures
def scene(rng):
    w.truth.reset_scene(rng, task)
    p, m = w.object_pose("pod"), w.object_pose("machine")
    return p.position, world_point(m, [c.compartment_x, 0, 0]), np.rad2deg(m.yaw)
s = load_summaries("runs/challenge2/demos/challenge/insert-pod", task, limit=10)
for d in s:
    print("demo", d.episode, "W", [x.round(4) for x in d.waypoints])
for t in (1, 14, 0, 3):
    pod, axis, yaw = scene(trial_rng(0, t))
    print("trial", t, "pod", pod.round(4), "axis", axis[:2].round(4), "machine yaw", round(yaw, 2))
for a in range(4):
    pod, axis, yaw = scene(attempt_seed(0, task, a))
    print("attempt", a, "pod", pod.round(4), "axis", axis[:2].round(4), "yaw", round(yaw, 2))
