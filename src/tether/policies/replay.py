"""The ``replay`` baseline: the demo the Tether score would choose, executed as recorded.

It matches and scores demos exactly like the Tether policy (so both pick the same source) and
then skips the warp: the difference between the two rows is what warping buys.
"""

from __future__ import annotations

from collections.abc import Sequence

from tether.policies.base import NoFeasibleDemoError, Plan
from tether.policies.tether import TetherPolicy
from tether.world import Observation


class ReplayPolicy:
    name = "replay"

    def __init__(self, selector: TetherPolicy) -> None:
        self.selector = selector

    @property
    def privileged(self) -> bool:
        return self.selector.privileged

    def plan(self, observation: Observation, candidates: Sequence[int] | None = None) -> Plan:
        diags, clock = self.selector.assess(observation, candidates)
        feasible = [g for g in diags if g.feasible]
        if not feasible:
            raise NoFeasibleDemoError("no feasible demo to replay", diags)
        best = min(feasible, key=lambda g: g.score)
        demo = next(d for d in self.selector.demos if d.episode == best.episode)
        return Plan(demo.actions.copy(), demo.episode, demo.waypoint_idx, demo.waypoints, diags, clock)
