"""An .rrd written so that nobody finds half a file under its name: the recording goes to a
temporary name beside it, renamed into place when it is complete. An interrupted run keeps
what it logged, but never in place of a file that was there before it."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import rerun as rr


def partial_path(path: Path) -> Path:
    """Where :func:`saved_rrd` writes ``path`` until it is complete."""
    return path.with_name(f".{path.name}.partial")


def interrupted_path(path: Path) -> Path:
    """Where an interrupted run keeps what it logged when ``path`` existed before it."""
    return path.with_name(f"{path.stem}.interrupted{path.suffix}")


@dataclass
class SavedRrd:
    """Where the file of a :func:`saved_rrd` block is once the block has ended."""

    path: Path
    interrupted: bool = False


@contextmanager
def saved_rrd(rec: rr.RecordingStream, path: Path, blueprint) -> Iterator[SavedRrd]:
    """Save what ``rec`` logs in the block to ``path``, with ``blueprint`` as its default. When
    the block ends the file gets its footer and replaces ``path``. Interrupted by Ctrl-C
    (KeyboardInterrupt goes on up), it is a valid recording of what was logged, at ``path`` if
    there was no file there, else at :func:`interrupted_path` (``--force`` agrees to replace a
    file with a finished result, not with half of one). Any other failure leaves no file, and
    an existing ``path`` untouched."""
    tmp = partial_path(path)
    saved = SavedRrd(path)
    existed = path.exists()
    rec.save(str(tmp), default_blueprint=blueprint)
    try:
        try:
            yield saved
        except KeyboardInterrupt:
            saved.interrupted = True
            if existed:
                saved.path = interrupted_path(path)
            _finish(rec, tmp, saved.path)
            raise
        _finish(rec, tmp, path)
    finally:
        if tmp.exists():  # the block failed
            rec.disconnect()
            tmp.unlink(missing_ok=True)


def _finish(rec: rr.RecordingStream, tmp: Path, path: Path) -> None:
    rec.flush()
    rec.disconnect()  # writes the footer
    tmp.replace(path)
