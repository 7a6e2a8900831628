"""Values a user gives on the command line, parsed and checked before any work starts. Every
refusal is a :class:`UserError`: one line naming the flag or file, the value and what is allowed."""

from __future__ import annotations

import math
from pathlib import Path

from otpviz import BUNDLED_RECORDING
from otpviz.outputs import check_input, check_outputs


class UserError(Exception):
    """A problem with the user's input: reported as one line, exit code 2."""


def plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def parse_resolution(text: str) -> tuple[int, int]:
    from otpviz.sources.realsense import D435_RESOLUTIONS

    if text not in D435_RESOLUTIONS:
        raise UserError(f"--resolution {text!r} is not a D435 depth mode ({', '.join(D435_RESOLUTIONS)})")
    return D435_RESOLUTIONS[text]


def check_fps(fps: int) -> int:
    from otpviz.sources.realsense import D435_FPS

    if fps not in D435_FPS:
        raise UserError(f"--fps must be one of the D435's rates {', '.join(map(str, D435_FPS))}, got {fps}")
    return fps


def parse_vec3(text: str, option: str) -> list[float]:
    try:
        v = [float(c) for c in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 3 or not all(map(math.isfinite, v)):
        raise UserError(f"{option} must be three numbers x,y,z in meters, got {text!r}")
    return v


def parse_mount(camera: str, tilt: float):
    from otpviz.geometry import CameraMount

    if not -90.0 < tilt < 90.0:
        raise UserError(f"--tilt must be within (-90, 90) degrees, got {tilt}")
    return CameraMount(position_m=tuple(parse_vec3(camera, "--camera")), tilt_deg=tilt)


def recording_arg(recording: Path | None) -> Path:
    return check_input(recording or BUNDLED_RECORDING)


def check_rrd(path: Path | None, option: str, inputs, force: bool) -> None:
    if path is not None:
        if path.suffix != ".rrd":
            raise UserError(f"{path}: {option} writes an .rrd file")
        check_outputs([path], inputs, force)


def check_seed(seed: int) -> int:
    if not 0 <= seed < 2**32:
        raise UserError(f"--seed must be an integer in 0..{2**32 - 1}, got {seed}")
    return seed


def check_viewer(web: bool, save: Path | None) -> None:
    """A viewer needs a display, the web viewer, or a file to write, and only one of these."""
    from otpviz.viz.app import has_display

    if web and save is not None:
        raise UserError("give either --web (a viewer) or --save F.rrd (a file), not both")
    if save is None and not web and not has_display():
        raise UserError("no display for the native viewer: pass --web (viewer in a browser) or --save FILE.rrd")


def check_hand(hand: str) -> str:
    from otpviz.types import HANDS

    if hand not in HANDS:
        raise UserError(f"--hand must be right, left or any, got {hand!r}")
    return hand


def parse_pixel(text: str) -> tuple[int, int]:
    try:
        u, v = (int(c) for c in text.split(","))
    except ValueError:
        raise UserError(f"--init-pixel must be U,V (two integers), got {text!r}") from None
    return u, v


def check_workers(workers: int | None, scheduler: str | None = None) -> None:
    """A sane worker count; a scheduler that answers (before any progress is shown)."""
    if workers is not None and scheduler is not None:
        raise UserError("give --workers (local worker processes) or --scheduler (a Dask cluster's), not both")
    if workers is not None and not 1 <= workers <= 1024:
        raise UserError(f"--workers must be in 1..1024, got {workers}")
    if scheduler is not None:
        from otpviz.evaluation.parallel import connect

        connect(scheduler).close()


def check_window(start: float | None, stop: float | None, every: int) -> None:
    for flag, v in (("--from", start), ("--to", stop)):
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise UserError(f"{flag} must be a time >= 0 s, got {v}")
    if start is not None and stop is not None and stop <= start:
        raise UserError(f"--to {stop} s must come after --from {start} s")
    if not 1 <= every <= 1000:
        raise UserError(f"--every must be in 1..1000, got {every}")


def check_window_within(start: float | None, stop: float | None, span_s: tuple[float, float], recording: Path) -> None:
    """A --from/--to window must hold some of the recording's frames (``span_s``: first and last, s)."""
    first, last = span_s
    if start is not None and start > last:
        raise UserError(f"--from {start:g} s is after the last frame of {recording.name} ({first:.2f}..{last:.2f} s)")
    if stop is not None and stop < first:
        raise UserError(f"--to {stop:g} s is before the first frame of {recording.name} ({first:.2f}..{last:.2f} s)")


def check_suffix(path: Path | None, suffix: str, option: str) -> Path | None:
    if path is not None and path.suffix != suffix:
        raise UserError(f"{path}: {option} writes a {suffix} file")
    return path


def check_memory_limit(text: str) -> str:
    """A size as the rerun viewer takes it: 2GB, 500MB, 50%."""
    import re

    if not re.fullmatch(r"\d+(\.\d+)?\s*(B|kB|KB|MB|GB|TB|KiB|MiB|GiB|TiB|%)", text):
        raise UserError(f"--memory-limit {text!r}: give a size such as 2GB, 500MB or 50% (of the machine's memory)")
    return text
