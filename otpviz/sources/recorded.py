"""A recorded session, whichever file holds it: a RealSense recording (.db3, .bag) with its
sidecar beside it, or an .rrd otpviz wrote (a report), which carries its own (see
:mod:`otpviz.sources.report`). Every command that reads a recording opens it here."""

from __future__ import annotations

from pathlib import Path

from otpviz.sources.annotations import Annotation, annotation_from, read_annotation, sidecar_path
from otpviz.sources.realsense import RECORDING_SUFFIXES, RecordingSource, SourceError, time_span
from otpviz.sources.report import ReportSource, is_report_path, read_report

RECORDED_SUFFIXES = (*RECORDING_SUFFIXES, ".rrd")


def open_recorded(path: Path, realtime: bool = False) -> RecordingSource | ReportSource:
    """The source of a recording or a report (a context manager, then an iterator of frames)."""
    return ReportSource(path, realtime) if is_report_path(path) else RecordingSource(path, realtime=realtime)


def recorded_span(path: Path, exact: bool = False) -> tuple[float, float]:
    """(first, last) depth frame time (s, device clock); see :func:`time_span`."""
    if is_report_path(path):
        report = read_report(path, with_depth=False)
        return float(report.times_s[0]), float(report.times_s[-1])
    return time_span(path, exact)


def recorded_frames(path: Path) -> int:
    """How many depth frames a report holds, or a recording's sidecar says (0 if it does not say)."""
    import json

    if is_report_path(path):
        return len(read_report(path, with_depth=False).frame_numbers)
    try:
        return int(json.loads(sidecar_path(path).read_text())["n_frames"])
    except (OSError, KeyError, ValueError, TypeError):
        return 0


def recorded_gaps(path: Path) -> str | None:
    """For a report whose depth leaves frames out, a sentence saying so (a re-run tracks only
    the frames it has); else None."""
    return read_report(path, with_depth=False).describe_gaps() if is_report_path(path) else None


def recorded_annotation(path: Path, required: bool = False) -> Annotation | None:
    """The sidecar of a recording (beside it) or of a report (inside it, with the camera mount the
    run used), None where there is none; ``required``: DataError then."""
    if is_report_path(path):
        report = read_report(path, with_depth=False)
        if report.sidecar is None:
            if required:
                from otpviz.sidecars import DataError

                raise DataError(f"{path}: the run it reports had no sidecar (no reference OTP to score against)")
            return None
        return annotation_from(report.sidecar, Path(path), mount=report.mount)
    if not required and not sidecar_path(path).exists():
        return None
    return read_annotation(path)


def check_recorded_file(path: Path) -> None:
    """SourceError (one line) unless ``path`` has a recording's or a report's suffix."""
    if Path(path).suffix not in RECORDED_SUFFIXES:
        raise SourceError(f"{path}: not a recording (expected .db3 or .bag, or an .rrd otpviz wrote)")
