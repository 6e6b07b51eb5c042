"""Crash-safe file writes: a reader (or a resumed run) sees the old file or the new one, never
a half-written one."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import torch


def atomic_write(path: str | Path, write: Callable[[BinaryIO], None]) -> Path:
    """``write(handle)`` into ``path`` via a temp file in the same folder, fsync, then rename.

    ``os.replace`` within one folder is atomic on POSIX and Windows, so a process killed at any
    point leaves either the previous file or the complete new one (and at worst a stray
    ``.<name>.*.tmp`` next to it). The temp file must share the target's file system, which is
    why it is not put in ``/tmp``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            # the data must be on disk before the rename makes it the file's content
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_save(obj: Any, path: str | Path) -> Path:
    """``torch.save(obj)`` to ``path`` crash-safely (:func:`atomic_write`)."""
    return atomic_write(path, lambda handle: torch.save(obj, handle))
