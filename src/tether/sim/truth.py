"""The simulator's privileged truth, behind one handle: ``SimWorld.truth``.

Object poses, the task predicates, the causes that need a person, scene resets, and what the
simulator knew at each observation. Only components that declare themselves privileged take
this handle (the oracle matcher, the pose-oracle baseline, the symbolic planner, the sim judge,
the intervention scorer, the evaluation harness); the method's own parts see observations only.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tether.errors import SimError
from tether.sim import tasks as sim_tasks

if TYPE_CHECKING:
    from tether.sim.world import ObjectPose, SimWorld

ObjectState = dict[str, dict[str, list[float]]]  # name -> {"position": [...], "quat": [...]}
_REMEMBERED = 256  # observations whose object poses are kept


@dataclass(frozen=True)
class SceneRecord:
    """What the simulator knew about a scene: object poses and which object plays which role."""

    objects: ObjectState
    roles: dict[str, str]
    variant: str = "default"


@dataclass(frozen=True)
class TaskOutcome:
    success: bool
    reason: str


class SimTruth:
    """Privileged access to a :class:`SimWorld`. Not for vision components."""

    privileged = True

    def __init__(self, world: SimWorld) -> None:
        self.world = world
        self._seen: OrderedDict[str, SceneRecord] = OrderedDict()
        self._datasets: dict[str, list[dict[str, Any]]] = {}
        self._snapshots = 0

    # --- scene state ---------------------------------------------------------------------------

    def object_poses(self) -> dict[str, ObjectPose]:
        return self.world.object_poses()

    def object_state(self) -> ObjectState:
        return self.world.object_state()

    def scene(self) -> SceneRecord:
        w = self.world
        return SceneRecord(w.object_state(), {"fruit": w.fruit, "container": w.container}, w.variant)

    def role_locations(self) -> dict[str, str]:
        """Where the fruit and the container are, in the task library's vocabulary."""
        w = self.world
        return {"fruit": sim_tasks.location(w, w.fruit), "container": sim_tasks.location(w, w.container)}

    def snapshot(self) -> str:
        """Remember the scene as it is now under a fresh id (a start to evaluate a task against)."""
        self._snapshots += 1
        key = f"{self.world._uid}:snapshot{self._snapshots}"
        self.remember(key)
        return key

    def role_state(self) -> dict[str, dict[str, Any]]:
        """Per role, what a scene estimate claims, as the simulator knows it (to score the estimate)."""
        w = self.world
        out = {}
        for role, name in (("fruit", w.fruit), ("container", w.container)):
            pose = w.object_pose(name)
            upright = sim_tasks.is_upright(pose) if role == "container" else not sim_tasks.lying(w, name)
            out[role] = {"location": sim_tasks.location(w, name), "upright": bool(upright),
                         "on_table": not sim_tasks.fell_off(w, name),
                         "in_reach": not sim_tasks.out_of_reach(w, name),
                         "position": [round(float(v), 4) for v in pose.position]}
        return out

    def remember(self, frame_id: str) -> None:
        """Keep the scene as it is at observation ``frame_id`` (called by ``SimWorld.observe``)."""
        self._seen[frame_id] = self.scene()
        while len(self._seen) > _REMEMBERED:
            self._seen.popitem(last=False)

    def scene_at(self, origin: str) -> SceneRecord:
        """The scene behind an image: a live observation's ``frame_id``, or a recorded episode's
        first (``<dataset>#<index>@first``) or last (``@last``) frame."""
        if origin in self._seen:
            return self._seen[origin]
        root, sep, rest = origin.rpartition("#")
        index, _, which = rest.partition("@")
        if not sep or not index.isdigit() or which not in ("first", "last"):
            raise SimError(f"the simulator has no record of the scene behind {origin!r}")
        meta = self._episode_metadata(root, int(index))
        key = "initial_objects" if which == "first" else "final_objects"
        if key not in meta:
            raise SimError(f"episode {origin!r} carries no simulator record ({key}); was it recorded in sim?")
        roles = meta.get("roles") or {"fruit": "pineapple", "container": "bowl"}
        return SceneRecord(meta[key], dict(roles), str(meta.get("variant", "default")))

    def _episode_metadata(self, root: str, index: int) -> dict[str, Any]:
        metas = self._datasets.get(root)
        if metas is None or index >= len(metas):  # unseen, or a dataset that grew since (play)
            from tether.data import EpisodeDataset

            metas = [m.get("metadata") or {} for m in EpisodeDataset.open(Path(root)).episodes_meta()]
            self._datasets[root] = metas
        if index >= len(metas):
            raise SimError(f"{root} has no episode {index}")
        return metas[index]

    def poses_at(self, origin: str) -> dict[str, ObjectPose]:
        from tether.sim.world import ObjectPose

        return {n: ObjectPose(np.asarray(p["position"], float), np.asarray(p["quat"], float))
                for n, p in self.scene_at(origin).objects.items()}

    # --- predicates and interventions ------------------------------------------------------------

    def evaluate(self, task: str, before: str) -> TaskOutcome:
        """Whether ``task`` is done now, relative to the scene at observation ``before``."""
        ok, reason = sim_tasks.evaluate(self.world, task, self.poses_at(before))
        return TaskOutcome(ok, reason)

    def needs_intervention(self) -> str | None:
        """Why no task can fix the scene (an object fell, the container tipped, ...), else None."""
        return sim_tasks.needs_intervention(self.world)

    # --- resets (what a person does at a real cell) ------------------------------------------------

    def reset_scene(self, rng: np.random.Generator, task: str | None = None) -> None:
        """A fresh random scene laid out for ``task`` (any task when None), arm at home."""
        from tether.sim.layout import sample_layout

        self.world.reset(sample_layout(self.world, rng, task))

    def restore(self, objects: ObjectState) -> None:
        """Put objects back where a record says they were (resuming a run), arm at home, settled."""
        w = self.world
        w.reset({}, settle=False)
        w.pose_objects(objects)
        w.settle()

    # --- renders for the oracle -------------------------------------------------------------------

    def render_depth(self, cam: str) -> np.ndarray:
        return self.world.render_depth(cam)

    def render_segmentation(self, cam: str) -> np.ndarray:
        return self.world.render_segmentation(cam)
