"""A set of output files written together: a kill never leaves files of two runs side by side.

`OutputSet` stages every file that lands inside its folder in a hidden staging folder there
(``.staging-p{PID}-XXXXXXXX``). When the block ends without an exception:

1. ``manifest.json`` of the previous set is removed, then the files of the previous set that
   this run does not write (among `DEFAULT_NAMES`: report, recording, video);
2. the staged files are renamed into place (`os.replace`, same file system);
3. ``manifest.json`` is written last, atomically: the run id and the set's files.

A run killed before step 1 leaves the previous set untouched (plus a staging folder); one killed
during steps 1-2 leaves files of the new run only and no manifest. Staging folders of processes
that no longer run are removed when the next set is written there. Files outside the folder
(an absolute ``--rrd``) are written directly, each atomically, and named in the manifest.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
from pathlib import Path
from typing import Any

from gaitsim import jsonio
from gaitsim.atomic import _alive, remove_stale_temporaries

__all__ = ["DEFAULT_NAMES", "MANIFEST", "OutputSet", "remove_stale_staging"]

MANIFEST = "manifest.json"
#: The files of a validate set that a new set removes when it does not rewrite them (a gait in
#: the folder is never removed: it may be the input of the new run).
DEFAULT_NAMES = ("report.json", "run.rrd", "run.mp4")
_STAGING = re.compile(r"\.staging-p(?P<pid>[0-9]+)-[0-9a-f]{8}\Z")


def remove_stale_staging(folder: Path) -> int:
    """Removes the staging folders of killed runs in ``folder``; returns how many."""
    removed = 0
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    for entry in entries:
        m = _STAGING.match(entry.name)
        if m and entry.is_dir(follow_symlinks=False) and not _alive(int(m["pid"])):
            shutil.rmtree(entry.path, ignore_errors=True)
            removed += 1
    return removed


def _previous_files(folder: Path) -> list[str]:
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
        files = [str(f) for f in manifest.get("files", [])]
    except (OSError, ValueError, AttributeError):
        return list(DEFAULT_NAMES)
    return [f for f in files if f in DEFAULT_NAMES]


class OutputSet:
    """Context manager: `path` gives where to write each file; the set is moved in at the end."""

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder)
        self.run_id = secrets.token_hex(8)
        self.staging = self.folder / f".staging-p{os.getpid()}-{secrets.token_hex(4)}"
        self._moves: list[tuple[Path, Path, str]] = []
        self._outside: list[str] = []

    def __enter__(self) -> OutputSet:
        self.folder.mkdir(parents=True, exist_ok=True)
        remove_stale_staging(self.folder)
        remove_stale_temporaries(self.folder / MANIFEST)
        self.staging.mkdir()
        return self

    def path(self, final: str | os.PathLike[str]) -> Path:
        """Where to write ``final``: a staged path inside the folder, else ``final`` itself."""
        final = Path(final)
        try:
            rel = final.absolute().relative_to(self.folder.absolute())
        except ValueError:
            self._outside.append(str(final.absolute()))
            return final
        tmp = self.staging / rel
        tmp.parent.mkdir(parents=True, exist_ok=True)
        self._moves.append((tmp, self.folder / rel, rel.as_posix()))
        return tmp

    def __exit__(self, kind: Any, exc: Any, tb: Any) -> bool:
        if kind is None:
            self._commit()
        shutil.rmtree(self.staging, ignore_errors=True)
        return False

    def _commit(self) -> None:
        written = [rel for tmp, _, rel in self._moves if tmp.exists()]
        old = _previous_files(self.folder)
        (self.folder / MANIFEST).unlink(missing_ok=True)
        for rel in old:
            if rel not in written:
                (self.folder / rel).unlink(missing_ok=True)
        for tmp, final, _ in self._moves:
            if tmp.exists():
                final.parent.mkdir(parents=True, exist_ok=True)
                os.replace(tmp, final)
        jsonio.write_json(
            self.folder / MANIFEST,
            {"run_id": self.run_id, "files": written + self._outside},
        )
