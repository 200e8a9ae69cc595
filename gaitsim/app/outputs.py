"""Output paths of a command, checked before its work starts.

`check_outputs` takes every file and folder a command will write and refuses, with one line
naming the option: a file path that is an existing directory, a folder path that is an existing
file, a parent that is a file, a place where nothing can be created (probed by creating and
removing a temporary file in the nearest existing folder, so it also holds for root and read-only
file systems), and two outputs of one command on the same path.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

from gaitsim.errors import GaitsimError

__all__ = ["OutputError", "check_outputs"]


class OutputError(GaitsimError, ValueError):
    """An output path that cannot be written (one line naming the option)."""


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _writable_place(option: str, path: Path) -> None:
    """Checks the folders above ``path`` are folders and that the nearest existing is writable."""
    base = _nearest_existing(path.parent)
    if not base.is_dir():
        raise OutputError(f"{option} {str(path)!r}: {str(base)!r} is a file, not a folder")
    try:
        fd, name = tempfile.mkstemp(prefix=".gaitsim-probe.", dir=base)
    except OSError as exc:
        raise OutputError(
            f"{option} {str(path)!r}: cannot create files in {str(base)!r} ({exc.strerror or exc})"
        ) from None
    os.close(fd)
    os.unlink(name)


def check_outputs(
    files: Mapping[str, str | os.PathLike[str] | None],
    folders: Mapping[str, str | os.PathLike[str] | None] | None = None,
) -> None:
    """Raises `OutputError` unless every output can be written and no two share a path.

    Args:
        files: option name -> file path (None: not written).
        folders: option name -> folder path written as a whole (None: not written).
    """
    seen: dict[Path, str] = {}
    for option, path in {**files, **(folders or {})}.items():
        if path is None:
            continue
        resolved = Path(path).expanduser().resolve()
        if resolved in seen:
            raise OutputError(
                f"{option} {str(path)!r} is the same path as {seen[resolved]}: two outputs of"
                " one command would overwrite each other"
            )
        seen[resolved] = option
    for option, path in (folders or {}).items():
        if path is None:
            continue
        p = Path(path).expanduser()
        if p.exists() and not p.is_dir():
            raise OutputError(f"{option} {str(path)!r} is a file, expected a folder")
        _writable_place(option, p / "x")
    for option, path in files.items():
        if path is None:
            continue
        p = Path(path).expanduser()
        if p.is_dir():
            raise OutputError(f"{option} {str(path)!r} is a directory, expected a file path")
        if str(path).endswith(os.sep) or not p.name:
            raise OutputError(f"{option} {str(path)!r} ends with a separator, expected a file")
        _writable_place(option, p)
