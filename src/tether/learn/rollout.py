"""Closed-loop, receding-horizon execution of a :class:`ChunkPolicy` through any World.

Each policy step observes, predicts a chunk and executes its first ``action_steps`` actions at
the world's control rate, then looks again. The policy conditions on two consecutive frames
(t-1, t), as in training, so a chunk is executed as all but its last action, a look, the last
action, a look. Positions are clipped into the world's workspace box before anything moves (the
model may overshoot the box it was trained in by a little). The rollout ends at the step limit,
when ``done()`` says so (a caller-supplied stop rule, e.g. the simulator's predicates), or when
the world aborts an execution.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tether.episode import Episode
from tether.learn.predictor import ChunkPolicy
from tether.world import Observation, Recording, World, check_actions


@dataclass
class RolloutResult:
    steps: int  # actions executed
    chunks: int  # policy steps
    stopped: str  # "done", "step_limit" or "aborted: <reason>"
    inference_ms: list[float] = field(default_factory=list)  # wall ms per policy step
    inference_cpu_ms: list[float] = field(default_factory=list)
    clipped: int = 0  # actions whose position was clipped into the workspace
    episodes: list[Episode] = field(default_factory=list)  # recorded pieces, with ``record``

    @property
    def mean_inference_ms(self) -> float:
        return float(np.mean(self.inference_ms)) if self.inference_ms else 0.0


def clip_to_workspace(actions: NDArray[np.float64], world: World) -> tuple[NDArray[np.float64], int]:
    ws = world.workspace
    lo, hi = np.asarray(ws.minimum), np.asarray(ws.maximum)
    out = actions.copy()
    out[:, :3] = np.clip(out[:, :3], lo, hi)
    return out, int(np.any(out[:, :3] != actions[:, :3], axis=1).sum())


def rollout(world: World, policy: ChunkPolicy, *, max_steps: int, done: Callable[[], bool] | None = None,
            record: Recording | None = None) -> RolloutResult:
    """Run ``policy`` in ``world`` for at most ``max_steps`` control steps."""
    policy.reset()
    obs: Observation = world.observe(policy.cameras)
    history = [obs]
    res = RolloutResult(0, 0, "step_limit")
    while res.steps < max_steps:
        chunk = policy.act(history)
        res.chunks += 1
        res.inference_ms.append(policy.last_ms)
        res.inference_cpu_ms.append(policy.last_cpu_ms)
        chunk, clipped = clip_to_workspace(chunk[: max_steps - res.steps], world)
        res.clipped += clipped
        chunk = check_actions(chunk, world.workspace)
        pieces = [chunk[:-1], chunk[-1:]] if len(chunk) > 1 else [chunk]
        history = []
        for piece in pieces:
            outcome = world.execute(piece, record=record)
            res.steps += outcome.steps
            if outcome.episode is not None:
                res.episodes.append(outcome.episode)
            if outcome.aborted:
                res.stopped = f"aborted: {outcome.reason}"
                return res
            history.append(world.observe(policy.cameras))
        if done is not None and done():
            res.stopped = "done"
            break
    return res


def rollout_video_frames(result: RolloutResult) -> dict[str, NDArray[np.uint8]]:
    """The recorded pieces' frames joined per camera (each piece's last row repeats the next's first)."""
    if not result.episodes:
        return {}
    cams = result.episodes[0].cameras
    last = result.episodes[-1]
    return {c: np.concatenate([ep.frames[c][:-1] for ep in result.episodes] + [last.frames[c][-1:]])
            for c in cams}
