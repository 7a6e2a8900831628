"""The hand tracker as a small object: feed frames, get observations.

Initialization may be slow (an asynchronous initializer): frames that arrive meanwhile wait in a
bounded buffer and are tracked in order once it is done (the paper's catch-up). Every
observation carries its processing time and its delay from frame arrival to result.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from otpviz.geometry import CameraMount, project
from otpviz.tracking.body import BodyEstimate, BodyStatus
from otpviz.tracking.hand import TrackerConfig, TrackingFailure, check_depth, locate_hand
from otpviz.tracking.init import DepthInitializer, InitError, Initializer, InitJob
from otpviz.types import Frame, HandObservation, TrackStatus

log = logging.getLogger(__name__)


@dataclass
class TrackerStats:
    frames: int = 0  # frames given to process()
    skipped: int = 0  # out of order or repeated: not tracked
    bad: int = 0  # unusable frames (wrong shape or dtype)
    dropped: int = 0  # pushed out of a full catch-up buffer
    lost: int = 0  # observations marked LOST
    initializations: int = 0


class HandTracker:
    """``process(frame)`` returns the observations that became ready: none while an
    initialization runs, several when it finishes and the buffer is caught up."""

    def __init__(
        self,
        config: TrackerConfig | None = None,
        initializer: Initializer | None = None,
        mount: CameraMount | None = None,
        buffer_frames: int = 15,
        clock: Callable[[], float] = time.perf_counter,
        reanchor_frames: int = 5,
        reanchor_m: float = 0.1,
    ) -> None:
        if not 1 <= buffer_frames <= 1000:
            raise ValueError(f"buffer_frames must be in 1..1000, got {buffer_frames}")
        if reanchor_frames < 0 or reanchor_m <= 0:
            raise ValueError("reanchor_frames must be >= 0 and reanchor_m > 0")
        #: every this many frames an instant initializer looks for the hand again; if it is
        #: farther than reanchor_m from the tracked one, tracking restarts there (0 = never).
        #: A hand hanging beside the hip touches the thigh, and mean shift walks up the arm.
        self.reanchor_frames, self.reanchor_m = reanchor_frames, reanchor_m
        self._since_anchor = 0
        self.config = config or TrackerConfig()
        #: the same step, its x_approx held at the seed: for a restart whose mean shift slid off
        self._at_seed = replace(self.config, approx_search_m=0.005, extremity_weight=0.0)
        self.mount = mount
        self.initializer = initializer or DepthInitializer(mount)
        self.clock = clock
        self.stats = TrackerStats()
        self._buffer: deque[tuple[Frame, BodyEstimate | None]] = deque()
        self._buffer_frames = buffer_frames
        self._job: InitJob | None = None
        self._prev: np.ndarray | None = None  # camera frame
        self._velocity: np.ndarray | None = None  # camera frame, m/s
        self._prev_t = -math.inf
        self._last_number: int | None = None
        self._last_t = -math.inf
        self._was_lost = False
        self._pending_events: list[str] = []
        self._body: BodyEstimate | None = None  # the body on the frame being tracked

    def process(self, frame: Frame, body: BodyEstimate | None = None) -> list[HandObservation]:
        """Track ``frame``; ``body`` is the body tracker's estimate on the same frame, if any:
        it travels with the frame through the catch-up buffer to the initializer and into the
        observation."""
        self.stats.frames += 1
        if (self._last_number is not None and frame.frame_number <= self._last_number) or frame.timestamp_s <= self._last_t:
            self.stats.skipped += 1
            log.debug("skipping frame %d: out of order or repeated", frame.frame_number)
            return []
        self._last_number, self._last_t = frame.frame_number, frame.timestamp_s
        if len(self._buffer) >= self._buffer_frames:
            self._buffer.popleft()
            self.stats.dropped += 1
            if "buffer_overflow" not in self._pending_events:
                self._pending_events.append("buffer_overflow")
        self._buffer.append((frame, body))
        return self._pump()

    def flush(self, timeout_s: float = 10.0) -> list[HandObservation]:
        """At the end of a stream: wait for a running initialization and track what is buffered."""
        out: list[HandObservation] = []
        while self._job is not None or self._buffer:
            if self._job is not None and not self._job.wait(timeout_s):
                log.warning("initializer still running after %.1f s; %d frames dropped", timeout_s, len(self._buffer))
                self.stats.dropped += len(self._buffer)
                self._buffer.clear()
                self._job = None
                break
            out.extend(self._pump())
        return out

    # -- internals ---------------------------------------------------------------------------

    def _pump(self) -> list[HandObservation]:
        out: list[HandObservation] = []
        while True:
            if self._job is not None:
                if not self._job.done():
                    break
                out.append(self._finish_init(self._job))
                self._job = None
                continue
            if not self._buffer:
                break
            frame, body = self._buffer.popleft()
            self._body = body
            bad = self._check(frame)
            if bad is not None:
                out.append(bad)
            elif self._prev is None:
                self.stats.initializations += 1
                self._job = self.initializer.begin(frame, body)
                self._job.body = body
            else:
                out.append(self._track(frame))
        return out

    def _reanchor(self, frame: Frame) -> np.ndarray | None:
        """A fresh hand position from an instant initializer when tracking has drifted away."""
        self._since_anchor += 1
        if self.reanchor_frames == 0 or self._since_anchor < self.reanchor_frames:
            return None
        self._since_anchor = 0
        found = self.initializer.reanchor(frame, self._body, self._prev)
        return found if found is not None and np.linalg.norm(found - self._prev) > self.reanchor_m else None

    def _check(self, frame: Frame) -> HandObservation | None:
        try:
            check_depth(frame.depth, frame.intrinsics)
        except ValueError as exc:
            self.stats.bad += 1
            return self._observe(frame, TrackStatus.LOST, self.clock(), reason=f"bad frame: {exc}")
        return None

    def _finish_init(self, job: InitJob) -> HandObservation:
        frame, started = job.frame, self.clock()
        self._body = job.body
        try:
            start = job.result()
        except InitError as exc:
            return self._lost(frame, started, f"initialization failed: {exc}")
        event = "reinitialized" if self._was_lost else "initialized"
        return self._restart(frame, started, start, event, "initialization failed")

    def _restart(self, frame: Frame, started: float, start_m: np.ndarray, event: str, failure: str) -> HandObservation:
        """Track from ``start_m`` (camera frame) with no motion history: (re-)initialization."""
        try:
            est = locate_hand(frame.depth, frame.depth_scale, frame.intrinsics, start_m, self.config)
        except TrackingFailure as exc:
            return self._lost(frame, started, f"{failure}: {exc}")
        why = self.initializer.implausible(est.position, self._body)
        if why and not self.initializer.implausible(start_m, self._body):
            # mean shift slid off onto the thigh or the forearm: stay at the end of the arm found
            try:
                est = locate_hand(frame.depth, frame.depth_scale, frame.intrinsics, start_m, self._at_seed)
                why = self.initializer.implausible(est.position, self._body)
            except TrackingFailure:
                pass
            if why:  # the seed itself lies on the thigh behind the hand: trust the end of the arm
                est, why = replace(est, position=np.asarray(start_m, float)), ""
        if why:  # what the initializer found is not a hand at the end of an arm either
            return self._lost(frame, started, f"{failure}: {why}")
        self._was_lost = False
        self._prev, self._prev_t, self._velocity = est.position, frame.timestamp_s, None
        return self._observe(frame, TrackStatus.INITIALIZED, started, est=est, events=(event,))

    def _track(self, frame: Frame) -> HandObservation:
        started = self.clock()
        anchor = self._reanchor(frame)
        if anchor is not None:
            return self._restart(frame, started, anchor, "reanchored", "re-anchoring failed")
        try:
            dt = frame.timestamp_s - self._prev_t
            # search where the hand should be now: at 2 m/s it moves 7 cm a frame, and the point
            # closest to where it was is then on the wrist
            guess = self._prev if self._velocity is None else self._prev + self._velocity * min(dt, 0.1)
            root = self.initializer.arm_root(self._body)
            est = locate_hand(frame.depth, frame.depth_scale, frame.intrinsics, guess, self.config, root)
            jump = float(np.linalg.norm(est.position - self._prev))
            if jump > self.config.max_speed_mps * dt and self._velocity is not None:
                # the motion prior overshot onto another surface (the hand stopped or turned):
                # search again where the hand was
                try:
                    retry = locate_hand(frame.depth, frame.depth_scale, frame.intrinsics, self._prev, self.config, root)
                    retry_jump = float(np.linalg.norm(retry.position - self._prev))
                    if retry_jump < jump:
                        est, jump = retry, retry_jump
                except TrackingFailure:
                    pass  # the jump is what is reported
            if jump > self.config.max_speed_mps * dt:
                raise TrackingFailure(f"hand jumped {jump:.2f} m in {dt * 1000:.0f} ms ({jump / dt:.1f} m/s)")
        except TrackingFailure as exc:
            # the track lost the hand's surface, or slid off it faster than a hand moves (or the
            # hand snapped, as a skeleton's keypoint does): where the body shows the end of an arm
            # on this frame is what re-initializing would find on the next
            return self._search_body(frame, started, str(exc))
        why = self._leaving_view(frame, est.position) or self.initializer.cut_by_border(
            est.position, est.region, self._body, frame.intrinsics)
        if why:
            return self._lost(frame, started, why)
        why = self.initializer.implausible(est.position, self._body)
        if why:  # drifted onto the torso or a leg: look for the hand on the body again
            return self._search_body(frame, started, why)
        velocity = (est.position - self._prev) / dt
        self._prev, self._prev_t, self._velocity = est.position, frame.timestamp_s, velocity
        why = self.initializer.inside_surface(est.position, self._body)
        if why:
            # slid up the forearm or onto a thigh: the end of an arm, if the body has one, is the
            # hand; else the track goes on, not vouched for, to run back out to the hand
            self._since_anchor = 0
            found = self.initializer.reanchor(frame, self._body)
            if found is not None and np.linalg.norm(found - est.position) > self.reanchor_m:
                return self._restart(frame, started, found, "reanchored", "re-anchoring failed")
            return self._observe(frame, TrackStatus.HIDDEN, started, est=est, velocity=velocity, reason=why)
        # a forearm whose hand went behind the torso or the other arm: its end in view is no hand
        why = self.initializer.behind_surface(est.position, est.behind, self._body)
        if why:
            return self._observe(frame, TrackStatus.HIDDEN, started, est=est, velocity=velocity, reason=why)
        return self._observe(frame, TrackStatus.TRACKING, started, est=est, velocity=velocity)

    def _search_body(self, frame: Frame, started: float, why: str) -> HandObservation:
        """The track is no hand (``why``): re-anchor it where the initializer finds the hand on
        this frame, or lose it if it finds none. Renders, seeds 0 / 1, against losing it at once:
        the hand in view lost on dev 2.7 / 2.8 -> 1.7 / 1.7 %, on dev-variation 5.4 / 5.8 -> 4.5 /
        4.9 %; the hand hidden but reported tracked +0.3 / +0.1 and +0.7 / +0.4 points. 74 % of the
        frames it keeps in view are within 15 cm of the hand, as many as of the initializations
        on the frame after a loss (73 % on dev, 58 % on dev-variation)."""
        self._since_anchor = 0
        found = self.initializer.reanchor(frame, self._body)
        if found is None:
            return self._lost(frame, started, why)
        return self._restart(frame, started, found, "reanchored", "re-anchoring failed")

    def _leaving_view(self, frame: Frame, position: np.ndarray) -> str:
        """Why a hand at ``position`` (camera frame) is taken for gone ("" if it is not): the
        person left the view, or their torso is cut by the image's edge (tracked or not) and the
        hand is at that edge (what is tracked there is the stump of an arm cut by the edge)."""
        body = self._body
        if body is None or body.status is BodyStatus.TRACKED:
            return ""
        if body.status is BodyStatus.LOST and not body.in_view:
            return f"the person is out of view ({body.reason})"
        uv = project(frame.intrinsics, position)
        intr, m = frame.intrinsics, self.config.edge_margin_px
        if uv is None or not (m <= uv[0] < intr.width - m and m <= uv[1] < intr.height - m):
            return "the hand is leaving the view with the person"
        return ""

    @staticmethod
    def _cut_by_edge(est) -> str:
        """Why the hand ``est`` found is not wholly in sight ("" if it is): its region runs on out
        of view (at the image's edge or into the no-depth band at its left) farther out along the
        arm than the hand's estimate, so the end of the arm may lie beyond what is seen. Where the
        arm leaves the region's sphere in view (the cut) says which way "out along the arm" is; a
        region the sphere does not cut in view is all there is of the arm in view, and with a
        part beyond the edge it may be the arm's stump as well as its hand. A forearm running out
        of view behind a hand in view (an arm reaching in) runs out nearer the cut than the hand."""
        if not len(est.at_edge):
            return ""
        if est.cut_center is not None:
            out = float(np.max(np.linalg.norm(est.at_edge - est.cut_center, axis=1)))
            if out <= float(np.linalg.norm(est.position - est.cut_center)):
                return ""
        return "the hand runs into the image's edge: part of it, or all, is out of view"

    def _lost(self, frame: Frame, started: float, reason: str) -> HandObservation:
        self.stats.lost += 1
        self._prev = None
        self._was_lost = True
        return self._observe(frame, TrackStatus.LOST, started, reason=reason, events=("track_lost",))

    def _observe(self, frame, status, started, est=None, velocity=None, reason="", events=()) -> HandObservation:
        if est is not None and status is not TrackStatus.LOST:
            why = self._cut_by_edge(est)
            if why:
                status, reason = TrackStatus.HIDDEN, why
        ready = self.clock()
        events = tuple(self._pending_events) + tuple(events)
        self._pending_events.clear()
        obs = HandObservation(
            t=frame.timestamp_s,
            frame_number=frame.frame_number,
            status=status,
            processing_ms=(ready - started) * 1000.0,
            delay_ms=(ready - frame.arrival_s) * 1000.0,
            queue_ms=max(0.0, (started - frame.arrival_s) * 1000.0),
            events=events,
            reason=reason,
            frame=frame,
            body=self._body,
            body_robot=None if self._body is None else self._body.chest,
        )
        if est is not None:
            obs.position, obs.seed, obs.approx = est.position, est.seed, est.approx
            obs.region, obs.boundary, obs.behind, obs.velocity = est.region, est.boundary, est.behind, velocity
            if self.mount is not None:
                obs.position_robot = self.mount.to_robot(est.position)
                if velocity is not None:
                    obs.velocity_robot = velocity @ self.mount.rotation.T
        return obs
