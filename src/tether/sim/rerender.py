"""Render a recorded episode's frames again by executing its actions from its recorded start.

An episode recorded in simulation carries the simulator's record of where every object stood
(``initial_objects``), and its first state row says where the arm was. Put back there, the world
runs the same actions into the same states (MuJoCo is deterministic; checked per episode against the
recorded robot states and final object poses), so a dataset can be rebuilt from its trajectories
alone (:mod:`tether.data.trajectories`), or drawn again with other cameras. Light and sensor noise
are drawn afresh, so frames are not pixel-identical to the first recording. This reads simulator
state: it is a simulator tool, and every episode it writes says so in ``metadata["rerendered"]``.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from tether.data.trajectories import Trajectory
from tether.episode import STATE_JOINTS, STATE_TCP, Episode
from tether.errors import SimError
from tether.world import Recording

if TYPE_CHECKING:
    from tether.data.dataset import EpisodeDataset
    from tether.sim.world import SimWorld

# keys the simulator's rollout writes itself; a re-rendered episode gets them afresh
SIM_KEYS = ("variant", "scene", "roles", "initial_objects", "final_objects")
TCP_TOLERANCE_M = 1e-3  # recorded and replayed TCP positions, any row
OBJECT_TOLERANCE_M = 5e-3  # recorded and replayed final object positions


@dataclass(frozen=True)
class Replayed:
    """One episode executed again: the new episode (None when the replay did not reproduce it)."""

    episode: Episode | None
    tcp_error_m: float  # the largest TCP position difference from the recorded states
    object_error_m: float  # the largest final object position difference from the record
    predicates_success: bool  # the simulator's predicates after the replay (privileged; reports only)
    reason: str  # "ok", or why it was not kept

    @property
    def kept(self) -> bool:
        return self.episode is not None


def replay(world: SimWorld, episode: Episode, *, tcp_tolerance_m: float = TCP_TOLERANCE_M,
           object_tolerance_m: float = OBJECT_TOLERANCE_M) -> Replayed:
    """Execute ``episode``'s actions from its recorded start in ``world`` and record new frames.

    The new episode keeps the recorded label (``success``, e.g. play's judge) and metadata; it is
    kept only if its robot states and final object poses match the record within the tolerances.
    """
    from tether.sim import tasks as sim_tasks
    from tether.sim.world import ObjectPose

    meta = episode.metadata
    objects = meta.get("initial_objects")
    if not objects:
        raise SimError(f"a {episode.task} episode carries no simulator record of its start "
                       "(initial_objects): only episodes recorded in simulation can be re-rendered")
    if meta.get("scene") not in (None, world.config.fingerprint()):
        raise SimError(f"a {episode.task} episode was recorded in scene {meta['scene']}, this world is "
                       f"{world.config.fingerprint()}: pass the scene config it was recorded with")
    if meta.get("variant") not in (None, world.variant):
        raise SimError(f"a {episode.task} episode was recorded with variant {meta['variant']!r}, this "
                       f"world has {world.variant!r}")
    unknown = sorted(set(objects) - set(world.object_names))
    if unknown:
        raise SimError(f"the episode's objects {unknown} are not in this world ({world.object_names})")
    world.reset({}, settle=False)
    world.reset_robot(episode.state[0, STATE_JOINTS])
    world.pose_objects(objects)
    start = {n: ObjectPose(np.asarray(p["position"], float), np.asarray(p["quat"], float))
             for n, p in objects.items()}
    keep = {k: v for k, v in meta.items() if k not in SIM_KEYS}
    out = world.execute(episode.actions[:-1], record=Recording(episode.task, episode.instruction, keep))
    if out.episode is None:
        return Replayed(None, float("inf"), float("inf"), False, f"not executed: {out.reason}")
    new = out.episode
    tcp = float(np.abs(new.state[:, STATE_TCP] - episode.state[:, STATE_TCP]).max())
    final = meta.get("final_objects") or {}
    now = new.metadata["final_objects"]
    obj = max((float(np.linalg.norm(np.subtract(now[n]["position"], p["position"])))
               for n, p in final.items() if n in now), default=0.0)
    ok, _ = sim_tasks.evaluate(world, episode.task, start)
    if tcp > tcp_tolerance_m:
        return Replayed(None, tcp, obj, ok, f"arm went elsewhere ({tcp * 1000:.1f} mm from the record)")
    if obj > object_tolerance_m:
        return Replayed(None, tcp, obj, ok, f"objects ended elsewhere ({obj * 1000:.1f} mm from the record)")
    new.success = episode.success
    new.metadata["rerendered"] = {"tcp_error_m": tcp, "object_error_m": obj, "privileged": True}
    return Replayed(new, tcp, obj, ok, "ok")


def rerender(world: SimWorld, items: Iterable[Trajectory], out: EpisodeDataset,
             on_episode: Callable[[Trajectory, Replayed], None] | None = None,
             **tolerances: float) -> list[dict[str, object]]:
    """Replay every trajectory into ``out``, skipping those it already holds (a killed run resumes);
    one record per trajectory replayed now (source, kept, errors)."""
    if set(out.cameras) != set(world.camera_names):
        raise SimError(f"{out.root} records cameras {sorted(out.cameras)}, this world has "
                       f"{sorted(world.camera_names)}")
    rows: list[dict[str, object]] = []
    for t in pending(items, out):
        r = replay(world, t.episode, **tolerances)
        index = None
        if r.episode is not None:
            r.episode.metadata["rerendered"]["from"] = t.source
            index = out.append(r.episode)
        rows.append({"source": t.source, "task": t.episode.task, "kept": r.kept, "index": index,
                     "tcp_error_m": r.tcp_error_m, "object_error_m": r.object_error_m,
                     "label": t.episode.success, "predicates_success": r.predicates_success,
                     "reason": r.reason})
        if on_episode is not None:
            on_episode(t, r)
    return rows


def pending(items: Iterable[Trajectory], out: EpisodeDataset) -> list[Trajectory]:
    """The trajectories whose re-rendered episode ``out`` does not hold yet."""
    metas = (m.get("metadata") or {} for m in out.episodes_meta())
    done = {_key((m.get("rerendered") or {}).get("from")) for m in metas}
    return [t for t in items if _key(t.source) not in done]


def _key(source: object) -> str:
    return json.dumps(source, sort_keys=True)
