"""End-to-end evaluation on depth recordings: depth -> tracker -> predictors -> the protocol's
figures, plus the tracker's error against the ground truth where the sidecar has it."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from otpviz.evaluation.datasets import DataError
from otpviz.evaluation.runner import EvalResult
from otpviz.prediction.otp import PredictorConfig
from otpviz.session import EvalSink, Session, run
from otpviz.sources.annotations import read_annotation
from otpviz.sources.realsense import RECORDING_SUFFIXES, RecordingSource
from otpviz.tracking.init import DepthInitializer
from otpviz.tracking.tracker import HandTracker


def find_recordings(paths: list[Path]) -> list[Path]:
    """Recordings named by ``paths``: files, or folders scanned for .db3/.bag files."""
    found = []
    for p in map(Path, paths):
        if p.is_dir():
            hits = sorted(c for c in p.iterdir() if c.suffix in RECORDING_SUFFIXES and not c.name.startswith("."))
            if not hits:
                raise DataError(f"{p}: no recordings (.db3 or .bag) in this folder")
            found.extend(hits)
        elif not p.exists():
            raise DataError(f"{p}: no such file or folder")
        else:
            found.append(p)
    return found


def is_recording_path(p: Path) -> bool:
    p = Path(p)
    if p.suffix in RECORDING_SUFFIXES:
        return True
    return p.is_dir() and any(c.suffix in RECORDING_SUFFIXES for c in p.iterdir())


def evaluate_recordings(
    recordings: list[Path], configs: list[PredictorConfig], on_recording: Callable[[Path], None] | None = None
) -> EvalResult:
    names = [c.name for c in configs]
    scores = {n: [] for n in names}
    tracking = EvalSink(names)
    per_recording = {}
    skipped = 0
    for path in recordings:
        ann = read_annotation(path)
        if not ann.raw.get("valid", True):
            skipped += 1
            continue
        sink = EvalSink(names)
        with RecordingSource(path) as source:
            tracker = HandTracker(initializer=DepthInitializer(ann.mount, hand=ann.hand), mount=ann.mount)
            run(source, Session(tracker, configs, ann), [sink])
        for name, score in sink.scores(path.stem, ann.reference_otp, ann.transfer_time).items():
            scores[name].append(score)
        tracking.frames += sink.frames
        tracking.lost += sink.lost
        tracking.errors_m += sink.errors_m
        tracking.delays_ms += sink.delays_ms
        per_recording[path.stem] = sink.tracking()
        if on_recording is not None:
            on_recording(path)
    # tracking figures need ground truth; sidecars of real recordings have none
    summary = None
    if tracking.errors_m:
        summary = tracking.tracking() | {"recordings": per_recording}
    return EvalResult(configs=names, scores=scores, n_skipped=skipped, tracking=summary)

