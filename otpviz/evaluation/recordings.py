"""End-to-end evaluation on depth recordings: depth -> tracker -> predictors -> the protocol's
figures, plus the tracker's error against the ground truth where the sidecar has it."""

from __future__ import annotations

import functools
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from otpviz.evaluation.datasets import Motion
from otpviz.evaluation.metrics import MotionScore, Trace, score_motion
from otpviz.evaluation.runner import EvalResult, Skipped, collect, score_one
from otpviz.evaluation.truth import (HIDDEN_NEAR, HIDDEN_SEEN, MISSED, OFF_HAND_M, hand_error_m, hidden_run_start,
                                     reason_kind, verdict)
from otpviz.prediction.otp import PredictorConfig
from otpviz.session import SessionFrame, build_session, run
from otpviz.sidecars import DataError, check_transfer_time
from otpviz.sources.annotations import Annotation
from otpviz.sources.realsense import RECORDING_SUFFIXES
from otpviz.sources.recorded import RECORDED_SUFFIXES, open_recorded, recorded_annotation
from otpviz.types import PredictionStep, TrackStatus


#: the tracking figures' window before the reference transfer (the reach), s
REACH_WINDOW_S = 1.0
#: a tracked hand this far from the true one in the last second is on something else (m)
REACH_WRONG_M = OFF_HAND_M
#: where the sidecar has the ground truth at every frame, the predictors are also replayed with
#: it in place of a tracker's output, to show which stage of the chain loses the points:
#: name -> (the hand, the chest: "tracked" or "truth"; the frames: "tracked", "visible" (the
#: sidecar says the hand can be seen: what a perfect tracker could report) or "every")
TRUTH_REPLAYS = {
    "true chest": ("tracked", "truth", "tracked"),
    "true hand": ("truth", "tracked", "tracked"),
    "true hand and chest": ("truth", "truth", "tracked"),
    "truth where visible": ("truth", "truth", "visible"),
    "no tracker": ("truth", "truth", "every"),
}


@dataclass
class EvalSink:
    """A session sink: per-configuration traces and the tracker's figures against the ground
    truth (hand, its visibility, chest) where the sidecar has it."""

    configs: list[str]
    transfer_time: float | None = None
    steps: dict[str, list[PredictionStep]] = field(default_factory=dict)
    hand: list = field(default_factory=list)  # the tracked hand per frame, robot frame (m), NaN when lost
    times: list[float] = field(default_factory=list)  # each frame's observation time, s
    chest: list = field(default_factory=list)  # the body tracker's chest per frame (m), NaN without
    hand_truth: list = field(default_factory=list)  # the sidecar's hand per frame (m), NaN without
    chest_truth: list = field(default_factory=list)  # and its chest
    seeable: list = field(default_factory=list)  # per frame, whether the sidecar says the hand can be seen (None: unknown)
    #: TRUTH_REPLAYS name -> every configuration's score, where the sidecar allows them
    replays: dict[str, dict[str, MotionScore]] = field(default_factory=dict)
    errors_m: list[float] = field(default_factory=list)
    reach_errors_m: list[float] = field(default_factory=list)
    body_errors_m: list[float] = field(default_factory=list)
    delays_ms: list[float] = field(default_factory=list)
    frames: int = 0
    span_s: tuple[float, float] | None = None  # first and last frame time (device clock)
    lost: int = 0
    visible: int = 0
    lost_visible: int = 0
    reach: int = 0
    lost_reach: int = 0
    hidden: int = 0  # frames the sidecar says the hand cannot be seen in
    hidden_tracked: int = 0  # of those, reported tracked: the tracker followed something else
    hidden_tracked_near: int = 0  # ... within OFF_HAND_M of the hand (part of it in view, mostly)
    reported_hidden: int = 0  # frames the tracker reported HIDDEN (its position not vouched for)
    visible_reported_hidden: int = 0  # of those, frames the sidecar says the hand can be seen in
    reach_wrong: int = 0  # tracked frames in the last second more than REACH_WRONG_M from the true hand
    #: the hand in view but not reported (lost or HIDDEN): frames by the tracker's reason (reason_kind)
    missed_reasons: Counter = field(default_factory=Counter)
    #: the hand hidden but reported tracked: frames by how their run began (truth.hidden_run_start)
    hidden_tracked_starts: Counter = field(default_factory=Counter)
    _verdict: str | None = field(default=None, init=False, repr=False)  # the latest frame's (truth.verdict)
    _run_start: str = field(default="", init=False, repr=False)  # how the current hidden-but-tracked run began

    def on_frame(self, sf: SessionFrame) -> None:
        self.frames += 1
        obs = sf.observation
        self.span_s = (obs.t if self.span_s is None else self.span_s[0], obs.t)
        lost = obs.status is TrackStatus.LOST
        reported_hidden = obs.status is TrackStatus.HIDDEN
        in_reach = self.transfer_time is not None and self.transfer_time - REACH_WINDOW_S - 1e-6 <= obs.t <= self.transfer_time + 1e-6
        self.lost += lost
        self.visible += bool(sf.hand_visible)
        self.lost_visible += bool(sf.hand_visible) and lost
        self.reach += in_reach
        self.lost_reach += in_reach and lost
        hidden = sf.hand_visible is False
        self.hidden += hidden
        judged = verdict(obs.seen, obs.position_robot, sf.truth, sf.hand_visible)
        self.hidden_tracked += judged in HIDDEN_SEEN
        self.hidden_tracked_near += judged == HIDDEN_NEAR
        if judged == MISSED:
            self.missed_reasons[reason_kind(obs.reason)] += 1
        if judged in HIDDEN_SEEN:
            if self._verdict not in HIDDEN_SEEN:
                self._run_start = hidden_run_start(obs.events, obs.status is TrackStatus.INITIALIZED, self._verdict)
            self.hidden_tracked_starts[self._run_start] += 1
        self._verdict = judged
        self.reported_hidden += reported_hidden
        self.visible_reported_hidden += bool(sf.hand_visible) and reported_hidden
        if obs.seen:
            self.delays_ms.append(obs.delay_ms)
            if (e := hand_error_m(obs.position_robot, sf.truth)) is not None:
                self.errors_m.append(e)
                if in_reach:
                    self.reach_errors_m.append(e)
                    self.reach_wrong += e > REACH_WRONG_M
        if sf.chest_truth is not None and obs.body_robot is not None:
            self.body_errors_m.append(float(np.linalg.norm(obs.body_robot - sf.chest_truth)))
        self.hand.append(obs.position_robot if obs.seen and obs.position_robot is not None else np.full(3, np.nan))
        self.times.append(obs.t)
        self.chest.append(_or_nan(obs.body_robot))
        self.hand_truth.append(_or_nan(sf.truth))
        self.chest_truth.append(_or_nan(sf.chest_truth))
        self.seeable.append(sf.hand_visible)
        for name in self.configs:
            self.steps.setdefault(name, []).append(sf.steps[name])

    def close(self) -> None:
        pass

    def scores(self, name: str, reference_otp: np.ndarray, transfer_time: float):
        hand = np.array(self.hand).reshape(-1, 3)
        return {c: score_motion(name, c, Trace.from_steps(self.steps.get(c, [])), reference_otp, transfer_time, hand)
                for c in self.configs}

    def replay(self, ann: Annotation, configs: list, hand: str, chest: str, frames: str) -> dict[str, MotionScore] | None:
        """Every configuration's score with its predictor fed, at the frames the hand was tracked
        (``frames="tracked"``, coasting through the others), could be seen (``"visible"``) or at
        every frame, the tracked or the true hand and chest (see TRUTH_REPLAYS); None where the
        truth asked for is missing at a frame, or for ``"visible"`` the hand's visibility."""
        hands = {"tracked": np.array(self.hand), "truth": np.array(self.hand_truth)}
        chests = {"tracked": np.array(self.chest), "truth": np.array(self.chest_truth)}
        t, h, c = np.array(self.times), hands[hand].reshape(-1, 3), chests[chest].reshape(-1, 3)
        if frames == "visible" and None in self.seeable:
            return None
        fed = {"tracked": np.isfinite(hands["tracked"].reshape(-1, 3)).all(axis=1),
               "visible": np.array(self.seeable, bool), "every": np.ones(len(t), bool)}[frames]
        truth = [a for name, a in ((hand, h), (chest, c)) if name == "truth"]
        if not len(t) or any(not np.isfinite(a).all() for a in truth):
            return None
        h = np.where(fed[:, None], h, np.nan)  # the frames not fed are coasted through, as in the session
        # as the session does: a repeated time (after a re-init) is not an observation
        keep = np.concatenate([[True], np.diff(t) > 0])
        motion = Motion(name=ann.path.stem, t=t[keep], hand=h[keep], robot_position=ann.robot_position,
                        human_position=ann.human_position, reference_otp=ann.reference_otp,
                        transfer_time=ann.transfer_time, chest=c[keep])
        return score_one(motion, configs)

    def merge(self, other: EvalSink) -> None:
        """Pool another recording's tracking figures into these."""
        for k in ("frames", "lost", "visible", "lost_visible", "reach", "lost_reach", "hidden", "hidden_tracked",
                  "hidden_tracked_near", "reach_wrong", "reported_hidden", "visible_reported_hidden"):
            setattr(self, k, getattr(self, k) + getattr(other, k))
        for k in ("errors_m", "reach_errors_m", "body_errors_m", "delays_ms"):
            getattr(self, k).extend(getattr(other, k))
        self.missed_reasons.update(other.missed_reasons)
        self.hidden_tracked_starts.update(other.hidden_tracked_starts)

    def tracking(self) -> dict:
        def median(v):
            return float(np.median(v)) if len(v) else None

        def p95(v):
            return float(np.percentile(v, 95)) if len(v) else None

        return {
            "frames": self.frames,
            "lost_frames": self.lost,
            "error_median_m": median(self.errors_m),
            "error_p95_m": p95(self.errors_m),
            "delay_ms_median": median(self.delays_ms),
            "visible_frames": self.visible,
            "lost_visible_frames": self.lost_visible,
            "reach_frames": self.reach,
            "reach_lost_frames": self.lost_reach,
            "hidden_frames": self.hidden,
            "hidden_tracked_frames": self.hidden_tracked,
            "hidden_tracked_near_frames": self.hidden_tracked_near,
            "reach_wrong_frames": self.reach_wrong,
            "reported_hidden_frames": self.reported_hidden,
            "visible_reported_hidden_frames": self.visible_reported_hidden,
            "visible_missed_reasons": dict(self.missed_reasons.most_common()),
            "hidden_tracked_starts": dict(self.hidden_tracked_starts.most_common()),
            "reach_error_median_m": median(self.reach_errors_m),
            "reach_error_p95_m": p95(self.reach_errors_m),
            "body_error_median_m": median(self.body_errors_m),
            "body_error_p95_m": p95(self.body_errors_m),
        }


def find_recordings(paths: list[Path]) -> list[Path]:
    """Recordings named by ``paths``: files (reports too), or folders scanned for .db3/.bag files
    (not for .rrd files: a folder often holds a recording and its export, the same run twice)."""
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
    if p.suffix in RECORDED_SUFFIXES:
        return True
    return p.is_dir() and any(c.suffix in RECORDING_SUFFIXES for c in p.iterdir())


def evaluate_recording(path: Path, configs: list) -> tuple[dict, EvalSink] | Skipped:
    """One recording end to end: (every configuration's score, the tracking figures), or
    Skipped for a recording whose sidecar marks it invalid. One task of a batch."""
    ann = recorded_annotation(path)
    if not ann.raw.get("valid", True):
        return Skipped.of(ann.raw)
    names = [c.name for c in configs]
    sink = EvalSink(names, transfer_time=ann.transfer_time)
    with open_recorded(path) as source:
        run(source, build_session(configs, ann), [sink])
    if sink.span_s is None:
        raise DataError(f"{path}: no depth frames to score")
    check_transfer_time(ann.transfer_time, *sink.span_s, ann.path)
    for key, rows in (("hand_truth", sink.hand_truth), ("chest_truth", sink.chest_truth)):
        covered = int(np.isfinite(np.array(rows).reshape(-1, 3)).all(axis=1).sum())
        if key in ann.raw and covered < sink.frames:  # figures over the covered frames alone would mislead
            raise DataError(f"{ann.path}: {key!r} has rows at {covered} of the {sink.frames} frames' times; it must "
                            "cover every frame (or be left out)")
    scores = sink.scores(path.stem, ann.reference_otp, ann.transfer_time)
    replays = {name: sink.replay(ann, configs, *spec) for name, spec in TRUTH_REPLAYS.items()}
    sink.replays = {name: r for name, r in replays.items() if r is not None}
    for per_frame in (sink.steps, sink.hand, sink.times, sink.chest, sink.hand_truth, sink.chest_truth, sink.seeable):
        per_frame.clear()  # scored here: what was fed need not travel back from a worker
    return scores, sink


def tracked_motion(path: Path) -> Motion:
    """A recording as the depth pipeline gives it to a predictor: the tracked hand and the body
    tracker's chest (robot frame; NaN while the body is lost) at every frame where the hand is
    tracked, with the sidecar's robot, human and reference OTP (otpviz fit trains on
    these). One task of a batch."""
    ann = recorded_annotation(path)
    sink = EvalSink([PredictorConfig().name], transfer_time=ann.transfer_time)
    with open_recorded(path) as source:
        run(source, build_session([PredictorConfig()], ann), [sink])
    if sink.span_s is None:
        raise DataError(f"{path}: no depth frames")
    hand = np.array(sink.hand).reshape(-1, 3)
    seen = np.isfinite(hand).all(axis=1)
    return Motion(name=path.stem, t=np.array(sink.times)[seen], hand=hand[seen], chest=np.array(sink.chest).reshape(-1, 3)[seen],
                  robot_position=ann.robot_position, human_position=ann.human_position, reference_otp=ann.reference_otp,
                  transfer_time=ann.transfer_time)


def evaluate_recordings(
    recordings: list[Path], configs: list[PredictorConfig], on_recording: Callable[[Path], None] | None = None,
    workers: int = 1, scheduler: str | None = None,
) -> EvalResult:
    """Every recording end to end, one task each (see :mod:`otpviz.evaluation.parallel`)."""
    from otpviz.evaluation.parallel import fan_out

    names = [p.stem for p in recordings]
    per_item, failures = fan_out(functools.partial(evaluate_recording, configs=configs), recordings, names, workers,
                                 scheduler, None if on_recording is None else (lambda k: on_recording(recordings[k])))
    result = collect(names, configs, [r if r is None or isinstance(r, Skipped) else r[0] for r in per_item], failures)
    per_item = [None if isinstance(r, Skipped) else r for r in per_item]  # the scored ones: (scores, sink)
    tracking = EvalSink([c.name for c in configs])
    per_recording = {}
    for name, r in zip(names, per_item):
        if r is not None:
            tracking.merge(r[1])
            per_recording[name] = r[1].tracking()
    # tracking figures need ground truth; sidecars of real recordings have none
    if tracking.errors_m:
        result.tracking = tracking.tracking() | {"recordings": per_recording}
    # replays only where every scored recording has them: figures over a subset would mislead
    failed = {f.index for f in failures}
    scored = [r[1] for k, r in enumerate(per_item) if r is not None and k not in failed]
    replays = [name for name in TRUTH_REPLAYS if scored and all(name in s.replays for s in scored)]
    result.truth_replays = {name: {c.name: [s.replays[name][c.name] for s in scored] for c in configs} for name in replays}
    return result


def _or_nan(x) -> np.ndarray:
    return np.full(3, np.nan) if x is None else np.asarray(x, float)
