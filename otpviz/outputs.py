"""Paths a user names: inputs looked at and outputs checked before any work starts. Outputs
are written under a temporary name and renamed on success, so a failed run leaves no new file
and never a partial one."""

from __future__ import annotations

import os
from pathlib import Path


class OutputError(ValueError):
    """An output that must not be written; the message is one line naming the file."""


#: otpviz writes an output under a longer name first (``.NAME.partial``, ``NAME.interrupted``):
#: an output's name leaves this many bytes of the file system's limit for it
TEMP_NAME_BYTES = 16


def resolved(path: Path) -> Path:
    """``path`` with every symlink followed; OutputError for a link that loops."""
    try:
        return Path(path).resolve()
    except (RuntimeError, OSError):  # Python 3.11 raises RuntimeError("Symlink loop ...")
        raise OutputError(f"{path}: is a symbolic link that loops (it never reaches a file)") from None


def check_input(path: Path) -> Path:
    """``path`` if it names something that exists and can be looked at; OutputError (one line)
    for a missing path, a name too long, a symlink loop or a folder that cannot be entered."""
    path = Path(path)
    resolved(path)
    try:
        os.stat(path)
    except FileNotFoundError:
        raise OutputError(f"{path}: no such file or folder") from None
    except OSError as exc:
        raise OutputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return path


def check_output(path: Path, force: bool) -> Path:
    """Refuse to overwrite without ``force``; the folder must exist and take a new file of a
    name this long (tried, not guessed from permission bits: /proc, /sys and read-only file
    systems refuse files that ``os.access`` allows)."""
    path = Path(path)
    resolved(path)
    parent = path.parent if str(path.parent) else Path(".")
    _check_name(path, parent)
    try:
        exists, is_dir, parent_is_dir = path.exists(), path.is_dir(), parent.is_dir()
    except OSError as exc:  # a folder's name too long, say
        raise OutputError(f"{path}: cannot be written ({exc.strerror or exc})") from None
    if exists and not force:
        raise OutputError(f"{path}: exists; pass --force to overwrite it")
    if is_dir:
        raise OutputError(f"{path}: is a folder, expected a file name")
    if not parent_is_dir:
        raise OutputError(f"{path}: folder {parent} does not exist")
    check_writable_folder(parent, path)
    return path


def check_writable_folder(folder: Path, output: Path | None = None) -> None:
    """OutputError naming ``output`` (else ``folder``) unless a file can be created in ``folder``."""
    import tempfile

    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".otpviz-probe-"):
            pass
    except OSError as exc:
        raise OutputError(f"{output or folder}: cannot write in folder {folder} ({exc.strerror or exc})") from None


def check_output_folder(folder: Path) -> Path:
    """An output folder (``synth --suite``, ``synth-motions``): an existing folder, or one that can
    be made in its nearest existing parent; checked before it is made."""
    folder = Path(folder)
    resolved(folder)
    try:
        if folder.exists() and not folder.is_dir():
            raise OutputError(f"{folder}: is a file, expected a folder")
        existing = next(p for p in (folder, *folder.parents) if p.exists() or p == Path("."))
        if not existing.is_dir():
            raise OutputError(f"{folder}: {existing} is a file, not a folder")
    except OSError as exc:  # a name too long, say
        raise OutputError(f"{folder}: cannot be made ({exc.strerror or exc})") from None
    check_writable_folder(existing, folder)
    for part in folder.relative_to(existing).parts if existing != folder else ():
        _check_name(Path(part), existing)
    return folder


def _check_name(path: Path, parent: Path) -> None:
    try:
        limit = os.pathconf(parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    n = len(os.fsencode(path.name))
    if n > limit - TEMP_NAME_BYTES:
        raise OutputError(f"{path.name[:40]}...: a name of {n} bytes; at most {limit - TEMP_NAME_BYTES} fit here "
                          f"(the file system takes {limit}, and otpviz writes under a longer name first)")


def check_outputs(outputs, inputs=(), force: bool = False) -> list[Path]:
    """The one rule for every command: an output may never resolve to an input or to another
    output of the same run, whatever ``force`` says (resolved paths: a symlink or ``./x`` is
    the same file); then each output is checked as by :func:`check_output`. ``outputs`` and
    ``inputs`` may hold None (an option not given)."""
    named = [Path(p) for p in outputs if p is not None]
    if sum(is_stdout(p) for p in named) > 1:
        raise OutputError("-: only one output can go to the standard output")
    outs = [p for p in named if not is_stdout(p)]
    ins = {resolved(p): Path(p) for p in inputs if p is not None}
    seen: dict[Path, Path] = {}
    for out in outs:
        real = resolved(out)
        if real in ins:
            raise OutputError(f"{out}: is an input of this run ({ins[real]}); choose another output")
        if real in seen:
            raise OutputError(f"{out}: is also another output of this run ({seen[real]})")
        seen[real] = out
    for out in outs:
        check_output(out, force)
    return outs


def is_stdout(path: Path | None) -> bool:
    """Whether a text output named ``path`` goes to the standard output: ``-``, as Unix tools
    take it (``./-`` is a file named ``-``)."""
    return path is not None and str(path) == "-"


def write_text_atomic(path: Path, text: str) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
