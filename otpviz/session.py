"""One source -> the hand tracker -> every selected predictor (fed the same observations) ->
sinks. Live viewing, replay, export and end-to-end eval are this session with different
sources and sinks, all built by :func:`build_session`. Data flows one way: the engine never
imports a sink, and sinks live in ``evaluation/`` and ``viz/``.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from otpviz.geometry import CameraMount
from otpviz.prediction.configs import make_predictor
from otpviz.prediction.otp import PredictorConfig, held_step
from otpviz.sources.annotations import Annotation
from otpviz.tracking.body import BodyTracker
from otpviz.tracking.hand import check_depth
from otpviz.tracking.init import DepthInitializer, Initializer
from otpviz.tracking.tracker import HandTracker
from otpviz.types import Frame, HandObservation, PredictionStep, TrackStatus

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
    hand_visible: bool | None = None  # whether the true hand can be seen (synthetic recordings)
    chest_truth: np.ndarray | None = None  # robot frame (m)
    reference_otp: np.ndarray | None = None
    reach_pct: float | None = None  # percent of the movement t_0 -> transfer (first config's t_0)
    time_to_transfer_s: float | None = None  # the sidecar's transfer time less this frame's (s)


class Sink(Protocol):
    def on_frame(self, sf: SessionFrame) -> None: ...
    def close(self) -> None: ...


class Session:
    """Per frame: the body tracker, then the hand tracker (fed the body), then every predictor:
    fed the hand and the body's chest, or told of a frame without a hand (``coast``)."""

    def __init__(self, tracker: HandTracker, configs: list[PredictorConfig], annotation: Annotation | None,
                 body: BodyTracker | None = None) -> None:
        if not configs:
            raise ValueError("a session needs at least one predictor configuration")
        self.tracker = tracker
        self.body = body
        self.configs = configs
        self.annotation = annotation
        if annotation is not None:
            robot, human = annotation.robot_position, annotation.human_position
        else:  # a live camera or a recording without a sidecar: the paper's setting
            robot = np.asarray(tracker.mount.position_m if tracker.mount else (0.0, 0.0, 1.1), dtype=float)
            human = robot + UNANNOTATED_HUMAN_OFFSET_M
        self.predictors = {c.name: make_predictor(c, robot, human) for c in configs}
        self._last: dict[str, PredictionStep] = {}
        self._hand: np.ndarray | None = None  # the latest hand, robot frame: its arm is not torso
        self.index = 0

    def process(self, frame: Frame) -> list[SessionFrame]:
        body = None
        if self.body is not None:
            try:
                check_depth(frame.depth, frame.intrinsics)
            except ValueError:
                pass  # the hand tracker reports the bad frame
            else:
                body = self.body.update(frame.depth, frame.depth_scale, frame.intrinsics, frame.timestamp_s, self._hand)
        return [self._step(obs) for obs in self.tracker.process(frame, body)]

    def flush(self) -> list[SessionFrame]:
        return [self._step(obs) for obs in self.tracker.flush()]

    def _step(self, obs: HandObservation) -> SessionFrame:
        # the body tracker keeps the arm out of the torso wherever the track is, hidden or not;
        # predictors get only a hand the tracker vouches for
        self._hand = obs.position_robot if obs.status is not TrackStatus.LOST else None
        seen = self._hand is not None and obs.seen
        for name, pred in self.predictors.items():
            try:
                self._last[name] = pred.update(obs.t, self._hand, obs.body_robot) if seen else pred.coast(obs.t, obs.body_robot)
            except ValueError as exc:  # an observation the predictor refuses: its last step holds
                log.debug("%s: %s", name, exc)
                self._last[name] = held_step(self._last.get(name), obs.t)
        steps = dict(self._last)
        ann = self.annotation
        sf = SessionFrame(
            index=self.index,
            frame=obs.frame,
            observation=obs,
            steps=steps,
            truth=ann.truth_at(obs.t) if ann else None,
            hand_visible=ann.visible_at(obs.t) if ann else None,
            chest_truth=ann.chest_at(obs.t) if ann else None,
            reference_otp=ann.reference_otp if ann else None,
            time_to_transfer_s=ann.transfer_time - obs.t if ann else None,
        )
        first = steps[self.configs[0].name]
        if ann is not None and first.t0 is not None and ann.transfer_time > first.t0:
            sf.reach_pct = 100.0 * (obs.t - first.t0) / (ann.transfer_time - first.t0)
        self.index += 1
        return sf


def build_session(
    configs: list,
    annotation: Annotation | None = None,
    mount: CameraMount | None = None,
    initializer: Initializer | None = None,
    hand: str = "right",
) -> Session:
    """The one pipeline builder: depth initializer -> hand tracker -> every configuration's
    predictor. With an annotation the camera mount and the hand side come from it; without one
    (a live camera, a recording with no sidecar) from ``mount`` (default: a D435 in the chest)
    and ``hand``. ``initializer`` replaces the depth initializer (``--init-pixel``)."""
    if annotation is not None:
        mount, hand = annotation.mount, annotation.hand
    mount = mount or CameraMount()
    tracker = HandTracker(initializer=initializer or DepthInitializer(mount, hand=hand), mount=mount)
    robot = annotation.robot_position if annotation is not None else None
    chest = float(annotation.human_position[2]) if annotation is not None else None
    return Session(tracker, configs, annotation, body=BodyTracker(mount, robot_m=robot, chest_height_m=chest))


def run(source: Iterable[Frame], session: Session, sinks: list, on_progress=None,
        waiting: threading.Event | None = None) -> int:
    """Drive ``session`` over ``source`` into ``sinks`` until the source ends; returns the
    number of frames read. ``waiting``, if given, is set while the session waits for its next
    frame (a sink logging behind the session takes its turn then). Ctrl-C ends the run early;
    sinks are always closed."""
    n = 0
    frames = iter(source)
    try:
        while True:
            if waiting is not None:
                waiting.set()
            frame = next(frames, None)
            if waiting is not None:
                waiting.clear()
            if frame is None:
                break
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
