"""Files written whole or not at all, for the job folders (:mod:`geods_cli.tables.jobs`): a reader,
or a process killed half-way, sees the old file or the new one, never a part; and what a record
vouches for is flushed to disk before the record is."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["fsync", "sync_tree", "write_atomic"]


def fsync(path: Path) -> None:
    """Flush the file or folder ``path`` to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(path: Path, write) -> None:
    """``write(binary file)`` into a temporary file beside ``path``, flushed to disk, then moved onto
    ``path``: a reader (or a process killed half-way) sees the old file or the new one, never a part."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def sync_tree(folder: Path) -> None:
    """Flush every file and folder under ``folder`` to disk: what a record vouches for is on disk
    before the record is (a power cut then never leaves a record pointing at lost data)."""
    for root, _, files in os.walk(folder):
        for name in files:
            fsync(Path(root) / name)
        fsync(Path(root))
