"""A world that replays a recorded episode: the method run over recordings of a cell, offline.

``RecordedWorld`` implements :class:`tether.world.World` from a LeRobot-v3 episode (a real cell's
recording, or any other): ``observe`` returns the episode's frames and robot state at the current
replay position; ``execute`` advances the replay by as many frames as actions were given and
records what was "seen" with the given actions. Nothing reacts to the actions — it is a replay,
not a simulator — so it is for inspecting decisions (what the policy plans from real images, what
a judge says), for tests that must not touch a simulator, and for debugging a pipeline end to end.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from tether.data import EpisodeDataset
from tether.episode import Episode
from tether.world import Observation, Outcome, Recording, RobotState, Workspace, WorldError, check_actions


class RecordedWorld:
    """Replays episode ``index`` of a dataset as a world (one frame per control step)."""

    def __init__(self, dataset: str | Path | EpisodeDataset, index: int = 0, *,
                 workspace: Workspace | None = None) -> None:
        ds = dataset if isinstance(dataset, EpisodeDataset) else EpisodeDataset.open(dataset)
        if not 0 <= index < len(ds):
            raise WorldError(f"{ds.root}: no episode {index} to replay (it has {len(ds)})")
        self.episode: Episode = ds.read(index)
        missing = [c for c in self.episode.frames if c not in self.episode.calibration]
        if missing:
            raise WorldError(f"episode {index} has no calibration for camera(s) {', '.join(missing)}")
        self._workspace = workspace or Workspace((0.2, -0.6, -0.1), (1.0, 0.6, 1.0))
        self._t = 0
        self._frames = 0
        self.name = f"{ds.root}#{index}"

    @property
    def cameras(self) -> tuple[str, ...]:
        return tuple(self.episode.frames)

    @property
    def workspace(self) -> Workspace:
        return self._workspace

    @property
    def control_hz(self) -> float:
        return float(self.episode.fps)

    def _robot(self, t: int) -> RobotState:
        s = self.episode.state[t]
        closed = bool(self.episode.actions[t, 7] >= 0.5)
        return RobotState(s[8:11].copy(), s[11:15].copy(), float(s[7]), closed, s[:7].copy())

    def observe(self, cameras: Sequence[str] | None = None) -> Observation:
        cams = list(cameras) if cameras is not None else list(self.cameras)
        for c in cams:
            if c not in self.episode.frames:
                raise WorldError(f"the recording has no camera {c!r} (it has {', '.join(self.cameras)})")
        t = self._t
        self._frames += 1
        return Observation({c: self.episode.frames[c][t] for c in cams},
                           {c: self.episode.calibration[c] for c in cams}, self._robot(t),
                           t / self.control_hz, f"{self.name}:{t}:{self._frames}")

    def execute(self, actions: ArrayLike, *, record: Recording | None = None,
                on_step: Callable[[int], None] | None = None) -> Outcome:
        try:
            acts = check_actions(actions, self._workspace)
        except WorldError as exc:
            return Outcome(None, 0, 0.0, aborted=True, reason=str(exc))
        n = len(self.episode)
        rows = [min(self._t + i, n - 1) for i in range(len(acts) + 1)]
        for i in range(len(acts)):
            if on_step is not None:
                on_step(i)
        self._t = rows[-1]
        seconds = len(acts) / self.control_hz
        if record is None:
            return Outcome(None, len(acts), seconds)
        ep = Episode(
            task=record.task, instruction=record.instruction, fps=self.episode.fps,
            frames={c: np.stack([f[r] for r in rows]) for c, f in self.episode.frames.items()},
            actions=np.vstack([acts, acts[-1:]]), state=self.episode.state[rows],
            calibration=dict(self.episode.calibration), success=None,
            metadata={"replayed_from": self.name, **dict(record.metadata)},
        )
        return Outcome(ep, len(acts), seconds)

    def go_home(self) -> Outcome:
        """Back to the start of the recording (where its arm was at home)."""
        self._t = 0
        return Outcome(None, 0, 0.0)

    def close(self) -> None:
        pass
