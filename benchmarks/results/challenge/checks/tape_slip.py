"""Hand check (usage: TRIAL_SEED N): per scene, the most the roll hung below the TCP while held, when
it was lost, and the outcome."""
import sys

import numpy as np

from tether.sim.challenge.config import scene_for
from tether.sim.challenge.tasks import held
from tether.sim.evaluation import trial_rng
from tether.sim.expert import ScriptedExpert
from tether.sim.world import SimWorld

task = "hang-tape"
w = SimWorld(scene_for(task), render=False, cameras=[])
seed, n = int(sys.argv[1]), int(sys.argv[2])
wins = 0
for i in range(n):
    rng = trial_rng(seed, i) if seed >= 0 else np.random.default_rng(i)
    w.truth.reset_scene(rng, task)
    start = w.truth.snapshot()
    plan = ScriptedExpert(w, rng).plan(task)
    offs, lost = [], None
    for t, a in enumerate(plan):
        w.step(a)
        if a[7] >= 0.5 and t > 40:
            if held(w, "tape"):
                offs.append(w.tcp_pose()[0][2] - w.object_pose("tape").position[2])
            elif lost is None:
                lost = t
    o = w.truth.evaluate(task, start)
    wins += o.success
    print(f"{i:2d} {o.success!s:5} offset max {max(offs) * 1000:5.1f} mm lost@{lost} {o.reason[:60]}",
          flush=True)
print("wins", wins, "/", n)
