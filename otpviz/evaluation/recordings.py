"""End-to-end evaluation on depth recordings: depth -> tracker -> predictors -> the protocol's
figures, plus the tracker's error against the ground truth where the sidecar has it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from otpviz.evaluation.metrics import Trace, score_motion
from otpviz.evaluation.runner import EvalResult
from otpviz.prediction.otp import PredictorConfig
from otpviz.session import SessionFrame, build_session, run
from otpviz.sidecars import DataError
from otpviz.sources.annotations import read_annotation
from otpviz.sources.realsense import RECORDING_SUFFIXES, RecordingSource
from otpviz.types import PredictionStep, TrackStatus


@dataclass
class EvalSink:
    """A session sink: per-configuration traces and tracking errors for the protocol's figures."""

    configs: list[str]
    steps: dict[str, list[PredictionStep]] = field(default_factory=dict)
    errors_m: list[float] = field(default_factory=list)
    delays_ms: list[float] = field(default_factory=list)
    frames: int = 0
    lost: int = 0

    def on_frame(self, sf: SessionFrame) -> None:
        self.frames += 1
        obs = sf.observation
        if obs.status is TrackStatus.LOST:
            self.lost += 1
        else:
            self.delays_ms.append(obs.delay_ms)
            if sf.truth is not None and obs.position_robot is not None:
                self.errors_m.append(float(np.linalg.norm(obs.position_robot - sf.truth)))
        for name in self.configs:
            self.steps.setdefault(name, []).append(sf.steps[name])

    def close(self) -> None:
        pass

    def scores(self, name: str, reference_otp: np.ndarray, transfer_time: float):
        return {c: score_motion(name, c, Trace.from_steps(self.steps.get(c, [])), reference_otp, transfer_time) for c in self.configs}

    def tracking(self) -> dict:
        e = np.array(self.errors_m)
        return {
            "frames": self.frames,
            "lost_frames": self.lost,
            "error_median_m": float(np.median(e)) if len(e) else None,
            "error_p95_m": float(np.percentile(e, 95)) if len(e) else None,
            "delay_ms_median": float(np.median(self.delays_ms)) if self.delays_ms else None,
        }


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
            run(source, build_session(configs, ann), [sink])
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
