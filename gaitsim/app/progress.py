"""Progress and quiet output of the commands: tqdm bars, elapsed-time displays, ``--quiet``.

* `bar` is a `tqdm.tqdm` progress bar on stderr (points of a sweep);
* `working` shows the elapsed time of one long step that has no count (a generator, an
  optimisation, a replay, a render), refreshed twice a second by a daemon thread;
* `Quiet` wraps a command's output stream for ``--quiet``: informational lines are dropped,
  while `verdict` lines (and errors, which go to stderr) still reach the real stream.

Bars and displays appear only on a terminal (tqdm's ``disable=None``) and never with ``--quiet``.
"""

from __future__ import annotations

import contextlib
import io
import sys
import threading
from collections.abc import Iterator
from typing import IO, Any

__all__ = ["Quiet", "bar", "is_quiet", "say", "set_quiet", "verdict", "working"]

_STATE = {"quiet": False}


def set_quiet(quiet: bool) -> None:
    """Turns the progress displays off (``--quiet``) or on again."""
    _STATE["quiet"] = bool(quiet)


def is_quiet() -> bool:
    """True under ``--quiet``."""
    return _STATE["quiet"]


class Quiet(io.TextIOBase):
    """An output stream that drops what is written; `verdict` writes to ``real``."""

    def __init__(self, real: IO[str]) -> None:
        super().__init__()
        self.real = real

    def writable(self) -> bool:  # noqa: D102 - io hook
        return True

    def write(self, text: str) -> int:  # noqa: D102 - io hook
        return len(text)


def say(out: IO[str] | None, text: str) -> None:
    """Prints an informational line (dropped under ``--quiet`` by the `Quiet` stream)."""
    if out is not None:
        print(text, file=out)


def verdict(out: IO[str], text: str) -> None:
    """Prints a line that ``--quiet`` keeps: a verdict, or the path of the main artefact."""
    print(text, file=getattr(out, "real", out))


def bar(total: int, desc: str, unit: str = "it", initial: int = 0) -> Any:
    """A tqdm bar on stderr (shown on a terminal only, never under ``--quiet``)."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        disable=True if is_quiet() else None,
        dynamic_ncols=True,
    )


@contextlib.contextmanager
def working(desc: str) -> Iterator[None]:
    """Shows ``desc: elapsed`` on stderr while the block runs (a step without a count)."""
    from tqdm import tqdm

    display = tqdm(
        total=None,
        desc=desc,
        bar_format="{desc}: {elapsed}",
        file=sys.stderr,
        disable=True if is_quiet() else None,
        leave=False,
    )
    stop = threading.Event()

    def tick() -> None:
        while not stop.wait(0.5):
            display.refresh()

    thread = None
    if not display.disable:
        thread = threading.Thread(target=tick, name="gaitsim-progress", daemon=True)
        thread.start()
    try:
        yield
    finally:
        stop.set()
        if thread is not None:
            thread.join()
        display.close()
