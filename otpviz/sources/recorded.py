"""A recorded session, whichever file holds it: a RealSense recording (.db3, .bag) with its
sidecar beside it, or an .rrd otpviz wrote (a report), which carries its own (see
:mod:`otpviz.sources.report`). Every command that reads a recording opens it here."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from otpviz.sidecars import DataError, check_transfer_time
from otpviz.sources.annotations import Annotation, annotation_from, read_annotation, sidecar_path
from otpviz.sources.realsense import RECORDING_SUFFIXES, RecordingSource, SourceError, time_span
from otpviz.sources.report import Report, ReportSource, is_report_path, read_report

RECORDED_SUFFIXES = (*RECORDING_SUFFIXES, ".rrd")
#: the playback span (see :func:`time_span`) is a frame's time, or the recorder's latency, off
PLAYBACK_SPAN_TOL_S = 0.1


@dataclass
class Recorded:
    """What a recording or a report says of itself before it is played, read once for a run
    (a report's file is read whole for it): its sidecar (see :func:`look_at`), the number of
    depth frames (a report's; a recording's sidecar's ``n_frames``, 0 where it does not say),
    what a report lacks (:meth:`Report.describe_gaps`) and its configurations' names."""

    path: Path
    annotation: Annotation | None
    frames: int
    gaps: str | None = None
    report_configs: list[str] = field(default_factory=list)
    span_s: tuple[float, float] | None = None  # a report's; a recording's once :meth:`span` has read it

    def span(self) -> tuple[float, float]:
        """(first, last) depth frame time (s, device clock); see :func:`time_span`."""
        if self.span_s is None:
            self.span_s = time_span(self.path)
        return self.span_s


def look_at(path: Path) -> Recorded:
    """What ``path`` (a recording or a report) says of itself. Its sidecar, if any (beside a
    recording; inside a report, with the camera mount the run used), must have its transfer time
    within the frames."""
    path = Path(path)
    if is_report_path(path):
        report = read_report(path, with_depth=False)
        found = Recorded(path, _report_annotation(report), len(report.frame_numbers), report.describe_gaps(),
                         report.configs, (float(report.times_s[0]), float(report.times_s[-1])))
    else:
        found = Recorded(path, read_annotation(path) if sidecar_path(path).exists() else None, _sidecar_frames(path))
    if found.annotation is not None:
        check_transfer_time(found.annotation.transfer_time, *found.span(), found.annotation.path, tol_s=PLAYBACK_SPAN_TOL_S)
    return found


def open_recorded(path: Path, realtime: bool = False) -> RecordingSource | ReportSource:
    """The source of a recording or a report (a context manager, then an iterator of frames)."""
    return ReportSource(path, realtime) if is_report_path(path) else RecordingSource(path, realtime=realtime)


def recorded_annotation(path: Path) -> Annotation:
    """The sidecar of a recording (beside it) or of a report (inside it, with the camera mount the
    run used); DataError if there is none."""
    if not is_report_path(path):
        return read_annotation(path)
    ann = _report_annotation(read_report(path, with_depth=False))
    if ann is None:
        raise DataError(f"{path}: the run it reports had no sidecar (no reference OTP to score against)")
    return ann


def _report_annotation(report: Report) -> Annotation | None:
    return None if report.sidecar is None else annotation_from(report.sidecar, report.path, mount=report.mount)


def _sidecar_frames(recording: Path) -> int:
    try:
        return int(json.loads(sidecar_path(recording).read_text())["n_frames"])
    except (OSError, KeyError, ValueError, TypeError):
        return 0


def check_recorded_file(path: Path) -> None:
    """SourceError (one line) unless ``path`` has a recording's or a report's suffix."""
    if Path(path).suffix not in RECORDED_SUFFIXES:
        raise SourceError(f"{path}: not a recording (expected .db3 or .bag, or an .rrd otpviz wrote)")
