"""Atomic artefacts: write to a temporary name in the target folder, rename when complete."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path"]

_MODE = 0o644  # final permissions of an artefact (mkstemp creates 0o600)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yields a temporary path next to ``path``; renames it onto ``path`` when the block succeeds.

    The temporary name keeps the suffix (``.run.k3j9x.mp4``) so that writers which pick a format
    from the extension (ffmpeg) still do. On an exception the temporary file is removed and
    ``path`` is left as it was, so a crash never leaves a truncated artefact.

    Args:
        path: the final file; its folder is created if missing.

    Yields:
        The temporary path to write (an empty file already exists there).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb") as fh:  # the bytes reach the disk before the name does
            os.fsync(fh.fileno())
        os.chmod(tmp, _MODE)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
