"""Atomic file writes: a temporary sibling made durable, then moved into place.

Readers never see a half-written file: each write goes to a unique temporary name (one that
LeRobot's ``*.parquet`` / ``*.mp4`` globs do not match), is fsynced, and is ``os.replace``-d
over its final name, after which the directory is fsynced too.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from tether.errors import DatasetError

TMP_MARK = ".tmp-"


def tmp_path(final: Path) -> Path:
    """A unique sibling name that LeRobot's ``*.parquet`` globs do not match."""
    return final.with_name(f"{final.name}{TMP_MARK}{os.getpid()}-{secrets.token_hex(4)}")


def fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def replace(tmp: Path, final: Path) -> None:
    """Make ``tmp`` durable, then atomically move it to ``final``."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, final)
    fsync_dir(final.parent)


def write_json_atomic(path: Path, obj: Any) -> None:
    tmp = tmp_path(path)
    try:
        tmp.write_text(json.dumps(obj, indent=4) + "\n", encoding="utf-8")
        replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_parquet_atomic(path: Path, table: pa.Table) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_path(path)
    try:
        pq.write_table(table, tmp, compression="snappy")
        replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def read_parquet(path: Path, what: str, columns: list[str] | None = None) -> pa.Table:
    """Read a parquet file; a missing, truncated or column-less file is a :class:`DatasetError`."""
    if not path.is_file():
        raise DatasetError(f"{what} {path} is missing")
    try:
        pf = pq.ParquetFile(path)
        if columns is not None:
            missing = [c for c in columns if c not in pf.schema_arrow.names]
            if missing:
                raise DatasetError(f"{what} {path} has no column(s) {missing}")
        return pf.read(columns=columns)
    except (pa.ArrowException, OSError) as exc:
        raise DatasetError(f"corrupt {what} {path}: {exc}") from exc
