"""Whole-or-absent files: datasets, reports and JSON figures are written atomically.

A reader (or a crash) never sees half a file: the bytes go to a temporary file in the
same directory, are fsynced, and the temporary is renamed over the target (`os.replace`
is atomic on POSIX within one file system); the directory is fsynced so the rename
itself survives a power cut. A failed write leaves the previous file, if any, intact.
Each writer gets its own temporary name, so two writers of one path cannot mix.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path beside `path` to write to (by any means, e.g. savefig); it replaces
    `path` when the block ends without an exception and is removed otherwise."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)


def write_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write `data` to `path` whole or not at all."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def save_png(figure: Any, path: str | os.PathLike[str], dpi: int = 110) -> Path:
    """Write a matplotlib figure as a PNG whole or not at all, and close it."""
    import matplotlib.pyplot as plt  # here: writers of data files need no matplotlib

    with atomic_path(path) as tmp:
        figure.savefig(tmp, dpi=dpi, format="png")
    plt.close(figure)
    return Path(path)
