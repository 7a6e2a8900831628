"""One source -> the hand tracker -> every selected predictor (fed the same observations) ->
sinks. Live viewing, replay, export and end-to-end eval are this session with different
sources and sinks; data flows one way and the engine never imports a sink.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from otpviz.evaluation.metrics import Trace, score_motion
from otpviz.prediction.configs import make_predictor
from otpviz.prediction.otp import PredictorConfig
from otpviz.sources.annotations import Annotation
from otpviz.tracking.tracker import HandTracker
from otpviz.types import Frame, HandObservation, Phase, PredictionStep, TrackStatus

log = logging.getLogger(__name__)

#: Without a sidecar the human is assumed to start 2 m in front of the robot's chest, chest 0.2 m
#: higher (the paper's approach from about 2 m); it fixes the interaction space and static OTP.
UNANNOTATED_HUMAN_OFFSET_M = np.array([0.0, 2.0, 0.2])


@dataclass
class SessionFrame:
    """Everything known after one frame: the frame, the tracker's observation, each
    configuration's prediction in force, and the ground truth where the sidecar has it."""

    index: int
    frame: Frame
    observation: HandObservation
    steps: dict[str, PredictionStep]
    truth: np.ndarray | None = None  # hand, robot frame (m)
    reference_otp: np.ndarray | None = None
    reach_pct: float | None = None  # percent of the movement t_0 -> transfer (first config's t_0)


class Sink(Protocol):
    def on_frame(self, sf: SessionFrame) -> None: ...
    def close(self) -> None: ...


class Session:
    def __init__(self, tracker: HandTracker, configs: list[PredictorConfig], annotation: Annotation | None) -> None:
        if not configs:
            raise ValueError("a session needs at least one predictor configuration")
        self.tracker = tracker
        self.configs = configs
        self.annotation = annotation
        if annotation is not None:
            robot, human = annotation.robot_position, annotation.human_position
        else:  # a live camera or a recording without a sidecar: the paper's setting
            robot = np.asarray(tracker.mount.position_m if tracker.mount else (0.0, 0.0, 1.1), dtype=float)
            human = robot + UNANNOTATED_HUMAN_OFFSET_M
        self.predictors = {c.name: make_predictor(c, robot, human) for c in configs}
        self._last: dict[str, PredictionStep] = {}
        self.index = 0

    def process(self, frame: Frame) -> list[SessionFrame]:
        return [self._step(obs) for obs in self.tracker.process(frame)]

    def flush(self) -> list[SessionFrame]:
        return [self._step(obs) for obs in self.tracker.flush()]

    def _step(self, obs: HandObservation) -> SessionFrame:
        if obs.status is not TrackStatus.LOST and obs.position_robot is not None:
            for name, pred in self.predictors.items():
                try:
                    self._last[name] = pred.update(obs.t, obs.position_robot, obs.body_robot)
                except ValueError as exc:  # a repeated timestamp after a re-init, say
                    log.debug("%s: %s", name, exc)
        steps = {name: self._last.get(name, PredictionStep(t=obs.t, phase=Phase.IDLE)) for name in self.predictors}
        ann = self.annotation
        sf = SessionFrame(
            index=self.index,
            frame=obs.frame,
            observation=obs,
            steps=steps,
            truth=ann.truth_at(obs.t) if ann else None,
            reference_otp=ann.reference_otp if ann else None,
        )
        first = steps[self.configs[0].name]
        if ann is not None and first.t0 is not None and ann.transfer_time > first.t0:
            sf.reach_pct = 100.0 * (obs.t - first.t0) / (ann.transfer_time - first.t0)
        self.index += 1
        return sf


@dataclass
class EvalSink:
    """Collects per-configuration traces and tracking errors for the protocol's figures."""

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


def run(source: Iterable[Frame], session: Session, sinks: list, on_progress=None) -> int:
    """Drive ``session`` over ``source`` into ``sinks`` until the source ends; returns the
    number of frames read. Ctrl-C ends the run early; sinks are always closed."""
    n = 0
    try:
        for frame in source:
            n += 1
            for sf in session.process(frame):
                for sink in sinks:
                    sink.on_frame(sf)
            if on_progress is not None:
                on_progress(n)
        for sf in session.flush():
            for sink in sinks:
                sink.on_frame(sf)
    finally:
        for sink in sinks:
            sink.close()
    return n
