"""tether.data.encoded: an episode encoded where it was recorded is stored as the raw one would be."""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path

import numpy as np
import pytest

from data_helpers import CAMERAS, FPS, assert_same_episode, make_episode
from tether.data import EpisodeDataset
from tether.data.encoded import EncodedEpisode, encode_episode
from tether.errors import DatasetError, EpisodeError


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*.mp4"))}


def test_encoded_episode_stores_as_the_raw_one(tmp_path: Path) -> None:
    raw = EpisodeDataset.create(tmp_path / "raw", FPS, CAMERAS)
    enc = EpisodeDataset.create(tmp_path / "enc", FPS, CAMERAS)
    for i in range(2):
        raw.append(make_episode(i))
        # through pickle, as a Ray worker returns it
        encoded = pickle.loads(pickle.dumps(encode_episode(make_episode(i))))
        assert isinstance(encoded, EncodedEpisode) and len(encoded) == len(make_episode(i))
        assert enc.append(encoded) == i
    back = EpisodeDataset.open(tmp_path / "enc")
    for i in range(2):
        assert_same_episode(back.read(i), make_episode(i))
        np.testing.assert_array_equal(back.read(i).frames["front"], raw.read(i).frames["front"])
    assert _files(tmp_path / "raw") == _files(tmp_path / "enc")  # the same encoder, the same bytes
    want, got = raw.stats(), back.stats()
    for feature, stats in want.items():
        for key, value in stats.items():
            np.testing.assert_allclose(got[feature][key], value, err_msg=f"{feature} {key}")


def test_encoded_episode_is_far_smaller_than_its_frames() -> None:
    ep = make_episode(0)
    encoded = encode_episode(ep)
    raw_bytes = sum(f.nbytes for f in ep.frames.values())
    assert sum(len(v.mp4) for v in encoded.videos.values()) < raw_bytes / 2


def test_encoded_episode_checks(tmp_path: Path) -> None:
    ds = EpisodeDataset.create(tmp_path / "ds", FPS, CAMERAS)
    encoded = encode_episode(make_episode(0))
    cam = next(iter(encoded.videos))
    short = dataclasses.replace(encoded, videos={**encoded.videos,
                                                 cam: dataclasses.replace(encoded.videos[cam], frames=1)})
    with pytest.raises(EpisodeError, match="frames for"):
        ds.append(short)
    missing = dataclasses.replace(encoded, videos={c: v for c, v in encoded.videos.items() if c != cam},
                                  calibration={})
    with pytest.raises(DatasetError, match="cameras"):
        ds.append(missing)
    wide = dataclasses.replace(encoded, videos={**encoded.videos,
                                                cam: dataclasses.replace(encoded.videos[cam], width=1)})
    with pytest.raises(DatasetError, match="dataset expects"):
        ds.append(wide)
    assert len(EpisodeDataset.open(tmp_path / "ds")) == 0  # nothing half-written was committed
