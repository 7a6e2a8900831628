"""Files otpviz writes: checked before any work starts, written under a temporary name and
renamed on success, so a failed run leaves no new file and never a partial one."""

from __future__ import annotations

import os
from pathlib import Path


class OutputError(ValueError):
    """An output that must not be written; the message is one line naming the file."""


def check_output(path: Path, force: bool) -> Path:
    """Refuse to overwrite without ``force``; the folder must exist and be writable."""
    path = Path(path)
    if path.exists() and not force:
        raise OutputError(f"{path}: exists; pass --force to overwrite it")
    if path.is_dir():
        raise OutputError(f"{path}: is a folder, expected a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"{path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise OutputError(f"{path}: folder {parent} is not writable")
    return path


def check_outputs(outputs, inputs=(), force: bool = False) -> list[Path]:
    """The one rule for every command: an output may never resolve to an input or to another
    output of the same run, whatever ``force`` says (resolved paths: a symlink or ``./x`` is
    the same file); then each output is checked as by :func:`check_output`. ``outputs`` and
    ``inputs`` may hold None (an option not given)."""
    outs = [Path(p) for p in outputs if p is not None]
    ins = {Path(p).resolve(): Path(p) for p in inputs if p is not None}
    seen: dict[Path, Path] = {}
    for out in outs:
        real = out.resolve()
        if real in ins:
            raise OutputError(f"{out}: is an input of this run ({ins[real]}); choose another output")
        if real in seen:
            raise OutputError(f"{out}: is also another output of this run ({seen[real]})")
        seen[real] = out
    for out in outs:
        check_output(out, force)
    return outs


def write_text_atomic(path: Path, text: str) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
