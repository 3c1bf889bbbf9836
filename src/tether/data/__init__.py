"""Episodes on disk in the LeRobot v3.0 dataset layout, readable without LeRobot installed.

Layout under ``root`` (the same files LeRobot writes, so ``LeRobotDataset(repo_id, root=root)``
loads a tether dataset)::

    meta/info.json                                  schema, counters, path templates
    meta/stats.json                                 per-feature stats over all episodes
    meta/tasks.parquet                              task string (pandas index) -> task_index
    meta/episodes/chunk-000/file-000.parquet        one row per episode: where its rows and
                                                    video frames are, per-episode stats and
                                                    tether's own ``tether/*`` columns
    data/chunk-000/file-000.parquet                 per-frame rows: action, observation.state,
                                                    timestamp, frame_index, episode_index,
                                                    index, task_index
    videos/observation.images.<cam>/chunk-000/file-000.mp4    H.264, yuv420p

tether writes one file per episode (``file_index`` = episode index within its chunk of
``chunks_size`` files), but reads files that hold several episodes, as LeRobot writes them.
Appends are crash safe, with ``meta/info.json`` as the single commit point
(:mod:`tether.data.writer`).

The LeRobot task string (``meta/tasks.parquet``, the episode's ``tasks``, what each frame's
``task_index`` points at) is the natural-language ``Episode.instruction``, which LeRobot's
language-conditioned policies read. Episode metadata LeRobot has no column for goes in
``tether/success``, ``tether/task`` (the task name, ``Episode.task``), ``tether/instruction``,
``tether/calibration`` ({camera: CameraCalibration.to_dict()} as JSON) and ``tether/metadata``
(JSON; numpy values become plain numbers and lists).

Datasets of older tether have the task name as LeRobot task string and no ``tether/task``;
they read back the same, and appends to them keep that layout, so that all their episode
metadata files keep one set of columns, which LeRobot needs to load them. Datasets written by
LeRobot with tether's features read back with ``task`` and ``instruction`` both the LeRobot task
string, ``success=False``, no calibration and empty metadata. Appending tether episodes to such
a dataset works for tether, but LeRobot then refuses the mix of episode metadata files with and
without ``tether/*`` columns.

Actions and state are stored as float32 (LeRobot's convention) and read back as float64, so
values round-trip to float32 precision (relative error about 6e-8). Frames are stored as lossy
H.264 (:mod:`tether.data.codec`).

Modules: ``schema`` (layout, info.json, tasks table, checks of what is on disk), ``files``
(atomic writes), ``codec`` (video), ``encoded`` (an episode whose videos were encoded where it
was recorded, a Ray worker), ``stats`` (meta/stats.json), ``reader`` (committed state, episodes,
frames), ``writer`` (the locked append and orphan clean-up), ``dataset`` (the handle).
"""

from tether.data.dataset import EpisodeDataset

__all__ = ["EpisodeDataset"]
