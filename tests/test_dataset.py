"""EpisodeDataset: LeRobot v3.0 layout, round trips, crash safety and corrupt-dataset errors."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from tether.dataset import EpisodeDataset
from tether.episode import ACTION_NAMES, STATE_NAMES, Episode
from tether.errors import DatasetError
from tether.geometry import CameraCalibration, intrinsics_from_fovy, look_at

FPS = 10
CAMERAS = {"front": (60, 80), "wrist": (48, 64)}  # (height, width)
FRAME_TOLERANCE = 3.0  # mean absolute error in 0..255 allowed by lossy H.264
TESTS_DIR = Path(__file__).resolve().parent
SRC_DIR = TESTS_DIR.parent / "src"


def make_frames(seed: int, n: int, h: int, w: int) -> np.ndarray:
    """Smooth moving colour gradients: realistic for H.264, different per seed and frame."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    frames = np.empty((n, h, w, 3), np.uint8)
    for t in range(n):
        r = 128 + 80 * np.sin(xx / w * 3.0 + 0.25 * t + seed)
        g = 128 + 80 * np.cos(yy / h * 3.0 - 0.15 * t + 0.5 * seed)
        b = 128 + 60 * np.sin((xx + yy) / (w + h) * 4.0 + 0.1 * t)
        frames[t] = np.stack([r, g, b], axis=-1).clip(0, 255).astype(np.uint8)
    return frames


def make_episode(seed: int, task: str | None = None, n: int | None = None) -> Episode:
    """A deterministic synthetic episode; ``seed`` decides everything not given."""
    rng = np.random.default_rng(seed)
    n = n if n is not None else 10 + 2 * (seed % 4)
    frames = {cam: make_frames(seed, n, h, w) for cam, (h, w) in CAMERAS.items()}
    calibration = {
        cam: CameraCalibration(
            name=cam,
            K=intrinsics_from_fovy(50.0 + seed % 20, w, h),
            world_from_camera=look_at([1.0 + 0.1 * seed, -0.3, 0.8], [0.0, 0.1, 0.0]),
            width=w,
            height=h,
        )
        for cam, (h, w) in CAMERAS.items()
    }
    actions = rng.normal(size=(n, len(ACTION_NAMES)))
    actions[:, 7] = (np.arange(n) > n // 2).astype(float)
    return Episode(
        task=task if task is not None else f"task-{seed % 3}",
        instruction=f"please do thing {seed}",
        fps=FPS,
        frames=frames,
        actions=actions,
        state=rng.normal(size=(n, len(STATE_NAMES))),
        calibration=calibration,
        success=seed % 2 == 0,
        metadata={
            "seed": np.int64(seed),
            "score": np.float32(0.5),
            "ids": np.arange(3),
            "ok": True,
        },
    )


def assert_same_episode(got: Episode, want: Episode, frames: bool = True) -> None:
    assert got.task == want.task
    assert got.instruction == want.instruction
    assert got.success == want.success
    assert got.fps == want.fps
    assert got.actions.dtype == np.float64 and got.state.dtype == np.float64
    np.testing.assert_allclose(got.actions, want.actions, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(got.state, want.state, rtol=1e-6, atol=1e-6)
    assert got.metadata == json.loads(json.dumps(want.metadata, default=lambda o: o.tolist()))
    assert set(got.calibration) == set(want.calibration)
    for cam, cal in want.calibration.items():
        np.testing.assert_array_equal(got.calibration[cam].K, cal.K)
        np.testing.assert_array_equal(got.calibration[cam].world_from_camera, cal.world_from_camera)
        assert (got.calibration[cam].width, got.calibration[cam].height) == (cal.width, cal.height)
    if frames:
        assert set(got.frames) == set(want.frames)
        for cam, fr in want.frames.items():
            assert got.frames[cam].shape == fr.shape and got.frames[cam].dtype == np.uint8
            err = np.abs(got.frames[cam].astype(np.int16) - fr.astype(np.int16)).mean()
            assert err < FRAME_TOLERANCE, f"{cam}: mean abs error {err:.2f}"


@pytest.fixture(scope="module")
def two_episode_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("base") / "ds"
    ds = EpisodeDataset.create(root, FPS, CAMERAS)
    ds.append(make_episode(0))
    ds.append(make_episode(1))
    return root


@pytest.fixture
def ds_copy(two_episode_dataset: Path, tmp_path: Path) -> Path:
    root = tmp_path / "ds"
    shutil.copytree(two_episode_dataset, root)
    return root


# ---------------------------------------------------------------------- round trips


def test_round_trip(tmp_path: Path) -> None:
    ds = EpisodeDataset.create(tmp_path / "ds", FPS, CAMERAS)
    ep = make_episode(4)
    assert ds.append(ep) == 0
    assert len(ds) == 1
    assert_same_episode(ds.read(0), ep)
    again = EpisodeDataset.open(tmp_path / "ds")
    assert len(again) == 1 and again.fps == FPS and again.cameras == CAMERAS
    assert again.robot_type == "franka_panda"
    assert_same_episode(again.read(0), ep)
    lite = again.read(0, load_frames=False)
    assert_same_episode(lite, ep, frames=False)
    assert lite.frames["front"].shape == (0, 60, 80, 3)


def test_read_frames_decodes_only_what_is_asked(ds_copy: Path) -> None:
    ds = EpisodeDataset.open(ds_copy)
    full = ds.read_frames(1, "front")
    assert full.shape == (len(make_episode(1)), 60, 80, 3)
    np.testing.assert_array_equal(ds.read_frames(1, "front", [0])[0], full[0])
    np.testing.assert_array_equal(ds.read_frames(1, "front", [7, 2, 7]), full[[7, 2, 7]])
    np.testing.assert_array_equal(ds.read_frames(1, "observation.images.front", [-1]), full[-1:])
    assert ds.read_frames(1, "wrist", []).shape == (0, 48, 64, 3)
    with pytest.raises(IndexError):
        ds.read_frames(1, "front", [len(full)])
    with pytest.raises(KeyError, match="front"):
        ds.read_frames(1, "side")
    with pytest.raises(IndexError):
        ds.read(2)


def test_multiple_episodes_and_tasks(tmp_path: Path) -> None:
    ds = EpisodeDataset.create(tmp_path / "ds", FPS, CAMERAS)
    tasks = ["stack", "push", "stack", "open drawer", "push"]
    eps = [make_episode(i, task=t) for i, t in enumerate(tasks)]
    assert [ds.append(e) for e in eps] == [0, 1, 2, 3, 4]
    ds = EpisodeDataset.open(tmp_path / "ds")
    assert ds.tasks == ["stack", "push", "open drawer"]
    meta = ds.episodes_meta()
    assert [m["index"] for m in meta] == [0, 1, 2, 3, 4]
    assert [m["task_index"] for m in meta] == [0, 1, 0, 2, 1]
    assert [m["success"] for m in meta] == [e.success for e in eps]
    assert [m["length"] for m in meta] == [len(e) for e in eps]
    assert meta[3]["instruction"] == "please do thing 3" and meta[3]["metadata"]["seed"] == 3
    for got, want in zip(ds, eps, strict=True):
        assert_same_episode(got, want)
    # per-frame columns: global index runs on across episodes, task_index follows tasks.parquet
    start = 0
    for i, e in enumerate(eps):
        t = pq.read_table(tmp_path / f"ds/data/chunk-000/file-{i:03d}.parquet")
        assert t["index"].to_pylist() == list(range(start, start + len(e)))
        assert set(t["task_index"].to_pylist()) == {meta[i]["task_index"]}
        start += len(e)
    assert ds.total_frames == start


# ---------------------------------------------------------------------- on-disk layout


def test_layout_matches_lerobot_v3(ds_copy: Path) -> None:
    info = json.loads((ds_copy / "meta/info.json").read_text())
    assert set(info) == {
        "codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks",
        "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits",
        "data_path", "video_path", "features",
    }  # fmt: skip
    e0, e1 = make_episode(0), make_episode(1)
    assert info["codebase_version"] == "v3.0"
    assert info["total_episodes"] == 2 and info["total_tasks"] == 2
    assert info["total_frames"] == len(e0) + len(e1)
    assert info["chunks_size"] == 1000 and info["fps"] == FPS
    assert info["splits"] == {"train": "0:2"}
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert (
        info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    )
    feats = info["features"]
    assert feats["action"] == {"dtype": "float32", "shape": [8], "names": list(ACTION_NAMES)}
    assert feats["observation.state"] == {
        "dtype": "float32", "shape": [15], "names": list(STATE_NAMES)
    }  # fmt: skip
    cam = feats["observation.images.front"]
    assert cam["dtype"] == "video" and cam["shape"] == [60, 80, 3]
    assert cam["names"] == ["height", "width", "channels"]
    assert cam["info"]["video.codec"] == "h264" and cam["info"]["video.pix_fmt"] == "yuv420p"
    assert cam["info"]["video.fps"] == FPS and cam["info"]["video.height"] == 60
    for key, dtype in [
        ("timestamp", "float32"),
        ("frame_index", "int64"),
        ("episode_index", "int64"),
        ("index", "int64"),
        ("task_index", "int64"),
    ]:
        assert feats[key] == {"dtype": dtype, "shape": [1], "names": None}

    # per-frame data
    data = pq.read_table(ds_copy / "data/chunk-000/file-001.parquet")
    assert data.column_names == [
        "action", "observation.state", "timestamp", "frame_index", "episode_index", "index",
        "task_index",
    ]  # fmt: skip
    assert data.schema.field("action").type == pa.list_(pa.float32(), 8)
    assert data.schema.field("observation.state").type == pa.list_(pa.float32(), 15)
    assert data.schema.field("timestamp").type == pa.float32()
    np.testing.assert_allclose(data["timestamp"].to_numpy(), np.arange(len(e1)) / FPS, atol=1e-6)
    assert data["episode_index"].to_pylist() == [1] * len(e1)

    # tasks: a pandas-style frame indexed by task
    tasks = pq.read_table(ds_copy / "meta/tasks.parquet")
    assert tasks.to_pydict() == {"task_index": [0, 1], "task": ["task-0", "task-1"]}
    assert tasks.schema.pandas_metadata["index_columns"] == ["task"]

    # episodes metadata
    row = pq.read_table(ds_copy / "meta/episodes/chunk-000/file-001.parquet").to_pylist()
    assert len(row) == 1
    row = row[0]
    assert row["episode_index"] == 1 and row["tasks"] == ["task-1"] and row["length"] == len(e1)
    assert (row["data/chunk_index"], row["data/file_index"]) == (0, 1)
    assert (row["dataset_from_index"], row["dataset_to_index"]) == (len(e0), len(e0) + len(e1))
    assert (row["meta/episodes/chunk_index"], row["meta/episodes/file_index"]) == (0, 1)
    for key in ("observation.images.front", "observation.images.wrist"):
        assert row[f"videos/{key}/chunk_index"] == 0 and row[f"videos/{key}/file_index"] == 1
        assert row[f"videos/{key}/from_timestamp"] == 0.0
        assert row[f"videos/{key}/to_timestamp"] == pytest.approx(len(e1) / FPS)
        assert (ds_copy / f"videos/{key}/chunk-000/file-001.mp4").is_file()
    assert row["tether/success"] is False and row["tether/instruction"] == e1.instruction
    calib = json.loads(row["tether/calibration"])
    assert CameraCalibration.from_dict(calib["wrist"]).width == 64
    assert json.loads(row["tether/metadata"])["ids"] == [0, 1, 2]
    assert np.asarray(row["stats/observation.images.front/mean"]).shape == (3, 1, 1)
    assert row["stats/action/count"] == [len(e1)]

    # video stream
    reader = imageio_ffmpeg.read_frames(
        str(ds_copy / "videos/observation.images.wrist/chunk-000/file-000.mp4")
    )
    meta = next(reader)
    reader.close()
    assert meta["codec"] == "h264" and tuple(meta["size"]) == (64, 48)
    assert meta["fps"] == FPS


def test_stats_json_aggregates_all_episodes(ds_copy: Path) -> None:
    stats = json.loads((ds_copy / "meta/stats.json").read_text())
    e0, e1 = make_episode(0), make_episode(1)
    keys = {"action", "observation.state", "observation.images.front", "observation.images.wrist",
            "timestamp", "frame_index", "episode_index", "index", "task_index"}  # fmt: skip
    assert set(stats) == keys
    for feat in keys:
        assert {"min", "max", "mean", "std", "count", "q01", "q50", "q99"} <= set(stats[feat])
    actions = np.concatenate([e0.actions, e1.actions]).astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(stats["action"]["mean"], actions.mean(0), atol=1e-9)
    np.testing.assert_allclose(stats["action"]["std"], actions.std(0), atol=1e-9)
    np.testing.assert_allclose(stats["action"]["min"], actions.min(0), atol=1e-9)
    np.testing.assert_allclose(stats["action"]["max"], actions.max(0), atol=1e-9)
    assert stats["action"]["count"] == [len(actions)]
    assert stats["index"]["max"] == [len(actions) - 1]
    img = stats["observation.images.front"]
    for key in ("min", "max", "mean", "std", "q01", "q99"):
        arr = np.asarray(img[key])
        assert arr.shape == (3, 1, 1) and np.all((arr >= 0) & (arr <= 1))
    frames = np.concatenate([e0.frames["front"], e1.frames["front"]]).reshape(-1, 3) / 255.0
    np.testing.assert_allclose(np.asarray(img["mean"]).ravel(), frames.mean(0), atol=1e-9)
    np.testing.assert_allclose(np.asarray(img["std"]).ravel(), frames.std(0), atol=1e-9)
    assert img["count"] == [len(e0) + len(e1)]  # short episodes: every frame sampled
    # what open() recomputes from the episodes metadata equals what append wrote
    again = EpisodeDataset.open(ds_copy).stats()
    for feat in keys:
        for key, value in stats[feat].items():
            np.testing.assert_allclose(again[feat][key], value, atol=1e-12)


# ---------------------------------------------------------------------- append checks


def test_append_rejects_mismatching_episodes(ds_copy: Path) -> None:
    ds = EpisodeDataset.open(ds_copy)
    ep = make_episode(5)
    bad_fps = make_episode(5)
    bad_fps.fps = 30
    with pytest.raises(DatasetError, match="fps"):
        ds.append(bad_fps)
    one_cam = make_episode(5)
    del one_cam.frames["wrist"], one_cam.calibration["wrist"]
    with pytest.raises(DatasetError, match="cameras"):
        ds.append(one_cam)
    small = make_episode(5)
    small.frames["front"] = small.frames["front"][:, :40]
    with pytest.raises(DatasetError, match="front"):
        ds.append(small)
    unserialisable = make_episode(5)
    unserialisable.metadata["thing"] = object()
    with pytest.raises(DatasetError, match="JSON"):
        ds.append(unserialisable)
    assert len(ds) == 2 and len(EpisodeDataset.open(ds_copy)) == 2
    assert ds.append(ep) == 2


def test_two_handles_append_without_duplicates(ds_copy: Path) -> None:
    a, b = EpisodeDataset.open(ds_copy), EpisodeDataset.open(ds_copy)
    assert a.append(make_episode(2)) == 2
    assert b.append(make_episode(3, task="new task")) == 3  # b notices a's commit
    assert a.append(make_episode(4, task="new task")) == 4
    ds = EpisodeDataset.open(ds_copy)
    assert [m["index"] for m in ds.episodes_meta()] == [0, 1, 2, 3, 4]
    assert ds.tasks == ["task-0", "task-1", "task-2", "new task"]
    assert_same_episode(ds.read(3), make_episode(3, task="new task"))


def test_create_rejects_bad_arguments(tmp_path: Path, ds_copy: Path) -> None:
    with pytest.raises(DatasetError, match="not empty"):
        EpisodeDataset.create(ds_copy, FPS, CAMERAS)
    with pytest.raises(DatasetError, match="even"):
        EpisodeDataset.create(tmp_path / "odd", FPS, {"front": (61, 80)})
    with pytest.raises(DatasetError, match="camera name"):
        EpisodeDataset.create(tmp_path / "name", FPS, {"front/left": (60, 80)})
    with pytest.raises(DatasetError, match="fps"):
        EpisodeDataset.create(tmp_path / "fps", 0, CAMERAS)


# ---------------------------------------------------------------------- LeRobot-style files


def _merge_into_shared_files(root: Path) -> None:
    """Rewrite a tether dataset the way LeRobot stores it: every episode in file-000."""
    ds = EpisodeDataset.open(root)
    n = len(ds)
    frames = {cam: [ds.read_frames(i, cam) for i in range(n)] for cam in CAMERAS}
    tables = [pq.read_table(root / f"data/chunk-000/file-{i:03d}.parquet") for i in range(n)]
    rows = [
        pq.read_table(root / f"meta/episodes/chunk-000/file-{i:03d}.parquet").to_pylist()[0]
        for i in range(n)
    ]
    for i in range(n):
        (root / f"data/chunk-000/file-{i:03d}.parquet").unlink()
        (root / f"meta/episodes/chunk-000/file-{i:03d}.parquet").unlink()
        for cam in CAMERAS:
            (root / f"videos/observation.images.{cam}/chunk-000/file-{i:03d}.mp4").unlink()
    pq.write_table(pa.concat_tables(tables), root / "data/chunk-000/file-000.parquet")
    for cam, (h, w) in CAMERAS.items():
        key = f"observation.images.{cam}"
        writer = imageio_ffmpeg.write_frames(
            str(root / f"videos/{key}/chunk-000/file-000.mp4"), (w, h), fps=FPS,
            codec="libx264", quality=None, macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-crf", "10", "-g", "4"],
        )  # fmt: skip
        writer.send(None)
        for fr in np.concatenate(frames[cam]):
            writer.send(np.ascontiguousarray(fr))
        writer.close()
        t = 0.0
        for row, ep_frames in zip(rows, frames[cam], strict=True):
            row[f"videos/{key}/file_index"] = 0
            row[f"videos/{key}/from_timestamp"] = t
            t += len(ep_frames) / FPS
            row[f"videos/{key}/to_timestamp"] = t
    for row in rows:
        row["data/file_index"] = 0
        row["meta/episodes/file_index"] = 0
        del row["tether/metadata"]  # LeRobot does not write tether's columns
    pq.write_table(pa.Table.from_pylist(rows), root / "meta/episodes/chunk-000/file-000.parquet")


def test_reads_files_holding_several_episodes(ds_copy: Path) -> None:
    ds = EpisodeDataset.open(ds_copy)
    ds.append(make_episode(2))
    before = [ds.read_frames(i, "front") for i in range(3)]
    _merge_into_shared_files(ds_copy)
    ds = EpisodeDataset.open(ds_copy)
    assert len(ds) == 3
    for i in range(3):
        got = ds.read(i)
        want = make_episode(i)
        want.metadata = {}
        assert_same_episode(got, want)
        assert np.abs(got.frames["front"].astype(int) - before[i]).mean() < FRAME_TOLERANCE
        full = got.frames["wrist"]
        np.testing.assert_array_equal(ds.read_frames(i, "wrist", [3, 0, len(full) - 1]),
                                      full[[3, 0, len(full) - 1]])  # fmt: skip
    assert ds.append(make_episode(3)) == 3  # goes to file-001 after the shared file-000
    assert (ds_copy / "data/chunk-000/file-001.parquet").is_file()
    again = EpisodeDataset.open(ds_copy)
    assert_same_episode(again.read(3), make_episode(3))
    assert_same_episode(again.read(1, load_frames=False), want_no_meta(1), frames=False)


def want_no_meta(seed: int) -> Episode:
    ep = make_episode(seed)
    ep.metadata = {}
    return ep


# ---------------------------------------------------------------------- crash safety

_WRITER = r"""
import os, signal, sys
sys.path.insert(0, sys.argv[1])
import tether.dataset as tds
from test_dataset import CAMERAS, FPS, make_episode

root, stage, kill_at = sys.argv[2], sys.argv[3], int(sys.argv[4])

def hook(s, idx):
    if s == stage and idx == kill_at:
        print(f"killing at {s} {idx}", flush=True)
        os.kill(os.getpid(), signal.SIGKILL)

tds._append_hook = hook
ds = tds.EpisodeDataset.create(root, FPS, CAMERAS)
for i in range(50):
    print(f"start {i}", flush=True)
    ds.append(make_episode(i))
    print(f"done {i}", flush=True)
sys.exit(3)
"""


def _writer(root: Path, stage: str, kill_at: int) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC_DIR), str(TESTS_DIR)])}
    return subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(TESTS_DIR), str(root), stage, str(kill_at)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )


def _check_recovered(root: Path, committed: int) -> None:
    """Committed episodes intact, leftovers ignored, next append gets the next index."""
    ds = EpisodeDataset.open(root)
    assert len(ds) == committed
    for i in range(committed):
        assert_same_episode(ds.read(i), make_episode(i))
    extra = make_episode(40, task="after crash")
    assert ds.append(extra) == committed
    again = EpisodeDataset.open(root)
    assert [m["index"] for m in again.episodes_meta()] == list(range(committed + 1))
    assert again.tasks == [*sorted({f"task-{i % 3}" for i in range(committed)}), "after crash"]
    assert again.total_frames == sum(len(make_episode(i)) for i in range(committed)) + len(extra)
    assert_same_episode(again.read(committed), extra)
    assert not [p for p in root.rglob("*") if ".tmp-" in p.name]
    meta_files = list((root / "meta/episodes").rglob("*.parquet"))
    data_files = list((root / "data").rglob("*.parquet"))
    assert len(meta_files) == len(data_files) == committed + 1
    assert again.stats()["action"]["count"][0] == again.total_frames


@pytest.mark.parametrize("stage", ["videos", "data", "episode_meta", "tasks", "stats"])
def test_kill_mid_append_loses_only_that_episode(tmp_path: Path, stage: str) -> None:
    root = tmp_path / "ds"
    proc = _writer(root, stage, kill_at=2)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == -signal.SIGKILL, out
    assert f"killing at {stage} 2" in out
    if stage != "videos":  # the killed writer left episode 2's data file behind
        assert (root / "data/chunk-000/file-002.parquet").is_file()
    assert len(EpisodeDataset.open(root)) == 2
    if stage in ("tasks", "stats"):  # uncommitted task 'task-2' is on disk but ignored
        assert EpisodeDataset.open(root).tasks == ["task-0", "task-1"]
        if stage == "stats":
            removed = EpisodeDataset.open(root).discard_uncommitted()
            assert root / "data/chunk-000/file-002.parquet" in removed
    _check_recovered(root, committed=2)


def test_external_sigkill_at_any_moment(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    proc = _writer(root, "never", kill_at=-1)
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.strip() == "start 3":
            break
    time.sleep(0.04)  # somewhere inside append(3): video encoding, most likely
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    committed = len(EpisodeDataset.open(root))
    assert committed >= 3
    _check_recovered(root, committed)


# ---------------------------------------------------------------------- corrupt or foreign


def test_open_missing_or_foreign_directories(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="does not exist"):
        EpisodeDataset.open(tmp_path / "nope")
    (tmp_path / "file").write_text("x")
    with pytest.raises(DatasetError, match="not a directory"):
        EpisodeDataset.open(tmp_path / "file")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="not a LeRobot dataset"):
        EpisodeDataset.open(tmp_path / "empty")


def _edit_info(root: Path, **changes: object) -> None:
    path = root / "meta/info.json"
    info = json.loads(path.read_text())
    info.update(changes)
    path.write_text(json.dumps(info))


def test_open_bad_info_json(ds_copy: Path) -> None:
    info = ds_copy / "meta/info.json"
    original = info.read_bytes()
    info.write_bytes(bytes(range(256)))
    with pytest.raises(DatasetError, match=r"corrupt .*info\.json"):
        EpisodeDataset.open(ds_copy)
    info.write_text('{"hello": "world"}')
    with pytest.raises(DatasetError, match="codebase_version"):
        EpisodeDataset.open(ds_copy)
    info.write_bytes(original)
    _edit_info(ds_copy, codebase_version="v2.1")
    with pytest.raises(DatasetError, match=r"v2\.1.*v3\.0"):
        EpisodeDataset.open(ds_copy)
    info.write_bytes(original)
    _edit_info(ds_copy, total_episodes=3)
    with pytest.raises(DatasetError, match=r"total_episodes=3.*episode\(s\) 2"):
        EpisodeDataset.open(ds_copy)
    info.write_bytes(original)
    _edit_info(ds_copy, total_frames=5)
    with pytest.raises(DatasetError, match="total_frames"):
        EpisodeDataset.open(ds_copy)
    info.write_bytes(original)
    feats = json.loads(original)["features"]
    feats["action"]["shape"] = [6]
    _edit_info(ds_copy, features=feats)
    with pytest.raises(DatasetError, match="'action' must have shape"):
        EpisodeDataset.open(ds_copy)


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_truncated_episode_metadata(ds_copy: Path) -> None:
    _truncate(ds_copy / "meta/episodes/chunk-000/file-001.parquet")
    with pytest.raises(DatasetError, match=r"corrupt episode metadata file .*file-001\.parquet"):
        EpisodeDataset.open(ds_copy)


def test_truncated_data_file(ds_copy: Path) -> None:
    _truncate(ds_copy / "data/chunk-000/file-001.parquet")
    ds = EpisodeDataset.open(ds_copy)  # only episode 1 is damaged
    assert_same_episode(ds.read(0), make_episode(0))
    with pytest.raises(DatasetError, match=r"corrupt data file .*data/chunk-000/file-001"):
        ds.read(1)


def test_truncated_tasks_file(ds_copy: Path) -> None:
    _truncate(ds_copy / "meta/tasks.parquet")
    with pytest.raises(DatasetError, match=r"tasks\.parquet"):
        EpisodeDataset.open(ds_copy)


def test_missing_or_truncated_video(ds_copy: Path) -> None:
    video = ds_copy / "videos/observation.images.wrist/chunk-000/file-001.mp4"
    original = video.read_bytes()
    video.unlink()
    with pytest.raises(DatasetError, match=r"episode 1: file .*wrist/chunk-000/file-001\.mp4"):
        EpisodeDataset.open(ds_copy)
    video.write_bytes(original[: len(original) // 3])
    ds = EpisodeDataset.open(ds_copy)
    with pytest.raises(DatasetError, match=r"wrist/chunk-000/file-001\.mp4"):
        ds.read(1)
