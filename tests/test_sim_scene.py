"""The scene's textures: written once, safely, when several processes build the same one at once."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from tether.sim import scene


def test_noise_texture_survives_a_second_writer_of_the_same_texture(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The race two jobs started together hit: both miss the file, and the second finishes its
    # write and rename while the first is still between its write and its rename.
    monkeypatch.setattr(scene, "_TEXTURE_DIR", tmp_path)
    real_imwrite = cv2.imwrite
    calls = []

    def imwrite_with_a_rival(name: str, img: np.ndarray) -> bool:
        calls.append(name)
        ok = real_imwrite(name, img)
        if len(calls) == 1:
            scene.noise_texture((0.5, 0.4, 0.3), 7, size=32)   # the rival, start to end
        return ok

    monkeypatch.setattr(scene.cv2, "imwrite", imwrite_with_a_rival)
    path = scene.noise_texture((0.5, 0.4, 0.3), 7, size=32)
    assert len(calls) == 2 and calls[0] != calls[1]           # each writer had its own file
    img = cv2.imread(str(path))
    assert img is not None and img.shape == (32, 32, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]   # no temporary left behind


def test_a_failed_texture_write_names_the_file_and_leaves_nothing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(scene, "_TEXTURE_DIR", tmp_path)
    monkeypatch.setattr(scene.cv2, "imwrite", lambda name, img: False)
    with pytest.raises(OSError, match="could not write texture"):
        scene.noise_texture((0.5, 0.4, 0.3), 7, size=32)
    assert list(tmp_path.iterdir()) == []
