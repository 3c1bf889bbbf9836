"""Play's components that see for themselves: planner, judge and intervention detector on the
scene estimated from the two calibrated views (:mod:`tether.perception`). Non-privileged.

* planner ``vision``: the task library searched from the estimated state (the same search as the
  simulator's ``symbolic`` planner, other input);
* judge ``vision``: the task's effect on the estimated state, before against after: the moved
  object at its target, the container upright, nothing else moved;
* detector ``vision``: the states no task can fix, seen: an object gone from the table or out of
  reach, the container tipped, a tall fruit lying, no task applicable, no progress.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from tether.interfaces import EvaluatorError, JudgeContext, PlannerError, Verdict
from tether.perception.estimator import SceneEstimate, SceneEstimator
from tether.play.interventions import NO_PROGRESS_ATTEMPTS, no_progress
from tether.play.planners import SearchPlanner, StateReader
from tether.play.record import AttemptRecord
from tether.play.registry import DETECTORS, JUDGES, PLANNERS, BuildContext
from tether.tasks import TaskLibrary
from tether.world import Observation

DISTURB_TOLERANCE = 0.05  # m an uninvolved object may move (as the simulator's predicate allows)
KNOWN = ("table", "shelf", "bowl")


def estimate_summary(est: SceneEstimate) -> dict[str, Any]:
    """What a play record keeps of an estimate (JSON): per role its location, pose and flags."""
    return {r: {"location": o.location, "upright": o.upright, "on_table": o.on_table, "in_reach": o.in_reach,
                "position": None if o.position is None else [round(v, 4) for v in o.position]}
            for r, o in est.objects.items()}


def _read_state(estimator: SceneEstimator) -> StateReader:
    def read(obs: Observation) -> dict[str, str]:
        locations = estimator.locations(obs)
        unknown = {r: loc for r, loc in locations.items() if loc not in KNOWN}
        if unknown:
            raise PlannerError("the scene is not clear from the views: "
                               + ", ".join(f"{r} {loc}" for r, loc in unknown.items()))
        return locations

    return read


class VisionJudge:
    name = "vision"
    privileged = False
    asynchronous = False  # cheap, and shares the estimator's cache

    def __init__(self, estimator: SceneEstimator) -> None:
        self.estimator = estimator

    def judge(self, before: Observation, after: Observation, context: JudgeContext) -> Verdict:
        task = context.task
        role, target = task.role, task.target
        if role is None or target is None:
            raise EvaluatorError(f"the vision judge needs a task that moves one object ({task.name} "
                                 "does not)")
        b, a = self.estimator.estimate(before), self.estimator.estimate(after)
        moved = a.objects[role]
        why = []
        if moved.location != target:
            why.append(f"{role} seen at {moved.location}, not {target}")
        if role == "container" and moved.upright is False:
            why.append("the container is not upright")
        for other, ob in b.objects.items():
            if other == role:
                continue
            oa = a.objects[other]
            if ob.position is not None and oa.position is not None:
                d = float(np.linalg.norm(np.subtract(oa.position[:2], ob.position[:2])))
                if d > DISTURB_TOLERANCE:
                    why.append(f"{other} moved {d:.3f} m")
            if ob.location != oa.location:
                why.append(f"{other} went from {ob.location} to {oa.location}")
            if other == "container" and ob.upright and oa.upright is False:
                why.append("the container was tipped over")
        ok = not why
        text = f"{role} seen at {moved.location}" if ok else "; ".join(why)
        return Verdict(ok, f"(vision) {text}", self.name)


class VisionDetector:
    name = "vision"
    privileged = False

    def __init__(self, estimator: SceneEstimator, library: TaskLibrary) -> None:
        self.estimator = estimator
        self.library = library

    def detect(self, after: Observation, recent: Sequence[AttemptRecord], progress: bool) -> str | None:
        est = self.estimator.estimate(after)
        objs = est.objects
        for role, o in objs.items():
            if o.location == "fallen" or not o.on_table:
                return f"{role} fell off the table (not seen on it)"
        c, f = objs.get("container"), objs.get("fruit")
        if c is not None and c.upright is False:
            return "container is not upright"
        if f is not None and f.upright is False and f.location in KNOWN:
            return "fruit is lying on its side"
        for role, o in objs.items():
            if o.position is not None and not o.in_reach:
                return f"{role} is out of reach"
        locations = est.locations
        if all(loc in KNOWN for loc in locations.values()) and not self.library.available(locations):
            return "no task of the library can run from this scene"
        if self.stuck(recent, progress, est):
            return f"no progress in {NO_PROGRESS_ATTEMPTS} attempts"
        return None

    def stuck(self, recent: Sequence[AttemptRecord], progress: bool, now: SceneEstimate) -> bool:
        window = list(recent[-(NO_PROGRESS_ATTEMPTS - 1):])
        positions = [None if r.seen is None else
                     {k: np.asarray(v["position"], float) for k, v in r.seen.items() if v.get("position")}
                     for r in window]
        return no_progress([*positions, now.positions()], [*(r.success for r in window), progress],
                           [*(r.intervention is not None for r in window), False])


def _estimator(ctx: BuildContext) -> SceneEstimator:
    if ctx.estimator is None:
        raise PlannerError("vision components need the cell's set-up (its empty views and layout)")
    return ctx.estimator()


PLANNERS.register("vision", lambda ctx: SearchPlanner(ctx.library, _read_state(_estimator(ctx)),
                                                      name="vision", privileged=False))
JUDGES.register("vision", lambda ctx: VisionJudge(_estimator(ctx)))
DETECTORS.register("vision", lambda ctx: VisionDetector(_estimator(ctx), ctx.library))
