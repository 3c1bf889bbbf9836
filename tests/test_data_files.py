"""tether.data.files: atomic writes leave the old file or the new one, never a part or a temp."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pytest

from tether.data.files import TMP_MARK, read_parquet, write_json_atomic, write_parquet_atomic
from tether.errors import DatasetError


def test_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "info.json"
    write_json_atomic(path, {"a": 1})
    with pytest.raises(TypeError):
        write_json_atomic(path, {"a": object()})
    assert json.loads(path.read_text()) == {"a": 1}
    write_json_atomic(path, {"a": 2})
    assert json.loads(path.read_text()) == {"a": 2}
    assert [p.name for p in tmp_path.iterdir()] == ["info.json"]


def test_parquet_round_trip_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "t.parquet"
    write_parquet_atomic(path, pa.table({"x": [1, 2, 3]}))
    assert read_parquet(path, "test file").to_pydict() == {"x": [1, 2, 3]}
    assert not [p for p in path.parent.iterdir() if TMP_MARK in p.name]
    with pytest.raises(DatasetError, match=r"has no column\(s\) \['y'\]"):
        read_parquet(path, "test file", columns=["y"])
    with pytest.raises(DatasetError, match=r"test file .* is missing"):
        read_parquet(tmp_path / "nope.parquet", "test file")
    path.write_bytes(path.read_bytes()[:10])
    with pytest.raises(DatasetError, match="corrupt test file"):
        read_parquet(path, "test file")
