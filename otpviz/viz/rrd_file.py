"""An .rrd written so that nobody finds half a file under its name: the recording goes to a
temporary name beside it, renamed into place when it is complete."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import rerun as rr


def partial_path(path: Path) -> Path:
    """Where :func:`saved_rrd` writes ``path`` until it is complete."""
    return path.with_name(f".{path.name}.partial")


@contextmanager
def saved_rrd(rec: rr.RecordingStream, path: Path, blueprint) -> Iterator[None]:
    """Save what ``rec`` logs in the block to ``path``, with ``blueprint`` as its default. When
    the block ends, or is interrupted by Ctrl-C (KeyboardInterrupt goes on up), the file gets
    its footer and replaces ``path``: a valid recording of what was logged. Any other failure
    leaves no file, and an existing ``path`` untouched."""
    tmp = partial_path(path)
    rec.save(str(tmp), default_blueprint=blueprint)
    try:
        try:
            yield
        except KeyboardInterrupt:
            _finish(rec, tmp, path)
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
