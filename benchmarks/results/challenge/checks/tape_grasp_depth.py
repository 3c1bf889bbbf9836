"""Hand check (usage: DEPTH_LO,HI CLEAR_LO,HI SEEDS N): the tape expert's grasp depth and slide
clearance on trial scenes of given seeds (chosen on seeds 3-7; the policy table's seed 0 only measured)."""
import sys

import tether.sim.challenge.expert as expert_module
from tether.sim.challenge.config import scene_for
from tether.sim.evaluation import trial_rng
from tether.sim.expert import ScriptedExpert
from tether.sim.world import SimWorld

DEPTH = tuple(float(x) for x in sys.argv[1].split(","))
CLEAR = tuple(float(x) for x in sys.argv[2].split(","))
seeds = [int(s) for s in sys.argv[3].split(",")]
n = int(sys.argv[4])
class Proxy:
    def __init__(self, rng):
        self.rng, self.k = rng, 0
    def uniform(self, lo=0.0, hi=1.0, size=None):
        self.k += 1
        if self.k == 3:  # ChallengeStyle draws speed and approach; then depth, then clear
            return self.rng.uniform(*DEPTH)
        if self.k == 4:
            return self.rng.uniform(*CLEAR)
        return self.rng.uniform(lo, hi, size)
    def __getattr__(self, name):
        return getattr(self.rng, name)

def patched(world, c, rng):
    return ORIG(world, c, Proxy(rng))

ORIG = expert_module.plan_tape
expert_module.plan_tape = patched
task = "hang-tape"
w = SimWorld(scene_for(task), render=False, cameras=[])
wins = tot = 0
fails = []
for s in seeds:
    for i in range(n):
        rng = trial_rng(s, i)
        w.truth.reset_scene(rng, task)
        start = w.truth.snapshot()
        out = w.execute(ScriptedExpert(w, rng).plan(task))
        o = w.truth.evaluate(task, start)
        wins += o.success and not out.aborted
        tot += 1
        if not o.success:
            fails.append((s, i, o.reason[:50]))
print(f"depth {DEPTH} clear {CLEAR}: {wins}/{tot}", fails[:6])
