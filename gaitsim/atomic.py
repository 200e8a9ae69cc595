"""Atomic artefacts: the one writer of files that must never be seen half-written.

A write goes to a temporary file in the target's folder (named ``.{stem}.XXXXXXXX{suffix}``, so
that a reader globbing ``*.json`` skips it by its leading dot while writers that pick a format
from the extension, such as ffmpeg, still see it), then:

1. the temporary file is flushed to disk (``os.fsync``) and given mode 0o644;
2. it is renamed over the target (``os.replace``, atomic on POSIX and Windows);
3. the folder is flushed too (``os.fsync`` of the directory), so the rename itself survives a
   power cut (skipped silently where a platform cannot open a directory).

On any exception the temporary file is removed and the target is left exactly as it was.
The target's folder is created when missing, unless the caller asks otherwise
(``parents=False``, used where a missing folder is an error the caller reports).

Stale temporaries: a write killed between creating its temporary and the rename (SIGKILL, a
power cut) leaves a ``.{stem}.XXXXXXXX{suffix}`` file behind. Each new write to the same target
first removes such leftovers of that target (and the ``.{name}.XXXXXXXX.tmp`` leftovers of the
trajectory writer this module replaced) when they were last modified more than `STALE_AFTER_S`
ago; younger ones may belong to a concurrent writer that is still running and are kept. A file
being written keeps a fresh modification time, so only abandoned ones age. Temporaries of other
targets never match (``.gait.v2.XXXXXXXX.npz`` is not a temporary of ``gait.npz``).
"""

from __future__ import annotations

import contextlib
import csv
import io
import os
import re
import tempfile
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path

__all__ = [
    "STALE_AFTER_S",
    "atomic_path",
    "remove_stale_temporaries",
    "write_bytes_atomic",
    "write_csv_atomic",
    "write_text_atomic",
]

STALE_AFTER_S = 3600.0  # a temporary untouched for this long is an abandoned write, s
_MODE = 0o644  # final permissions of an artefact (mkstemp creates 0o600)
_RANDOM = r"[a-z0-9_]{8}"  # the random part of a tempfile.mkstemp name


def _stale_pattern(path: Path) -> re.Pattern[str]:
    """Matches the temporary names of writes to ``path`` (this module's and the legacy ones)."""
    ours = rf"\.{re.escape(path.stem)}\.(?:p(?P<pid>[0-9]+)\.)?{_RANDOM}{re.escape(path.suffix)}"
    legacy = rf"\.{re.escape(path.name)}\.{_RANDOM}\.tmp"  # the former trajectory writer
    return re.compile(rf"(?:{ours}|{legacy})\Z")


def remove_stale_temporaries(path: str | os.PathLike[str], max_age: float = STALE_AFTER_S) -> int:
    """Removes leftover temporaries of earlier, killed writes to ``path``.

    Args:
        path: the target file.
        max_age: only temporaries last modified more than this many seconds ago are removed.

    Returns:
        The number of files removed.
    """
    path = Path(path)
    pattern = _stale_pattern(path)
    cutoff = time.time() - max_age
    removed = 0
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return 0
    for entry in entries:
        match = pattern.match(entry.name)
        if not match:
            continue
        pid = match.groupdict().get("pid")
        orphan = pid is not None and not _alive(int(pid))
        with contextlib.suppress(OSError):  # vanished, or not ours to remove
            if entry.is_file(follow_symlinks=False) and (orphan or entry.stat().st_mtime < cutoff):
                os.unlink(entry.path)
                removed += 1
    return removed


def _alive(pid: int) -> bool:
    """True when process ``pid`` runs on this machine (or may: no permission to signal it)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True
    return True


def _fsync_dir(folder: Path) -> None:
    """Flushes a folder's entries (the rename) to disk where the platform allows it."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, parents: bool = True) -> Iterator[Path]:
    """Yields a temporary path next to ``path``; renames it onto ``path`` when the block succeeds.

    The temporary name keeps the suffix (``.run.k3j9x_a2.mp4``) so that writers which pick a
    format from the extension (ffmpeg) still do. On an exception the temporary file is removed
    and ``path`` is left as it was, so a crash never leaves a truncated artefact. See the module
    docstring for the fsyncs and the removal of stale temporaries.

    Args:
        path: the final file.
        parents: create its folder (and parents) when missing; with False a missing folder
            raises `FileNotFoundError`.

    Yields:
        The temporary path to write (an empty file already exists there).
    """
    path = Path(path)
    if parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(path)
    fd, name = tempfile.mkstemp(
        prefix=f".{path.stem}.p{os.getpid()}.", suffix=path.suffix, dir=path.parent
    )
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
    _fsync_dir(path.parent)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes, *, parents: bool = True) -> Path:
    """Writes ``data`` to ``path`` atomically (see `atomic_path`) and returns the path."""
    with atomic_path(path, parents=parents) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text_atomic(
    path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8", parents: bool = True
) -> Path:
    """Writes ``text`` to ``path`` atomically (see `atomic_path`) and returns the path."""
    return write_bytes_atomic(path, text.encode(encoding), parents=parents)


def write_csv_atomic(
    path: str | os.PathLike[str],
    fieldnames: Sequence[str],
    rows: Iterable[Mapping],
    *,
    lineterminator: str = "\r\n",
) -> Path:
    """Writes ``rows`` as CSV with a header of ``fieldnames`` atomically; returns the path.

    ``lineterminator`` is `csv.DictWriter`'s (its default, CR LF, unless given).
    """
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(fieldnames), lineterminator=lineterminator)
    writer.writeheader()
    writer.writerows(rows)
    return write_text_atomic(path, text.getvalue())
