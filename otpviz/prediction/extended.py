"""``extended``: an OTP predictor for people who walk while they reach (beyond the paper).

The paper's method models the hand alone, in the robot frame. Here the hand is modelled relative
to the moving body (the human's chest):

* **A walking person** (chest approaching the robot faster than ``min_approach_mps``): the OTP is
  a linear function of where the chest is and goes and where the hand is (:func:`walking_features`,
  ``walking_weights``). The minimum-jerk model is not used here: on these 0.5 s on-the-fly reaches
  it was worse than the prior at every lead time, even with the true onset and end time. The
  prediction ends when the hand, having closed in fast on the predicted point, slows down near it,
  or stops approaching the robot; it is then the hand itself.
* **A standing person** (the paper's setting): the paper's static OTP (half-way between robot and
  chest) before the reach; reach onset detected on the hand's speed *relative to the chest*, t_0
  and x_0 taken back to where that relative motion began; then the paper's inverted minimum-jerk
  model on the chest-relative hand, with the end time from the relative speed peak (Feature 3),
  blended in linearly. A reach whose end time comes with the hand farther than
  ``end_near_robot_m`` from the robot is abandoned, not ended: a hesitant person's arm swing,
  step back or reach stopped short is no transfer, and the next reach starts afresh.
* Velocities are least-squares slopes and ignore samples that jump faster than a hand can move
  (tracking snaps of 0.25-0.57 m in 2-3 frames are in the data).

Causal, no training at run time. The constants below were fitted on dev motions 0-249 of the
dynamic-handover dataset (``../shared/datasets/dynamic-handover/dev``; ``scripts/fit_extended.py``
refits them); 250-299 were held out. Robot frame, meters and seconds throughout.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from otpviz.bounds import check_bounds
from otpviz.kinematics import least_squares_velocity, push_window
from otpviz.prediction.minjerk import minjerk_progress
from otpviz.prediction.otp import body_point, check_observation, held_step
from otpviz.types import Event, Phase, PredictionStep


#: fitted by scripts/fit_extended.py on dev motions 0-249; rows: the features of walking_features
WALKING_WEIGHTS: tuple = (
    (0.1162, 0.4423, 0.0674),
    (0.1754, 0.0941, -0.0569),
    (0.0695, 0.1435, 0.0123),
    (-0.0350, 0.0520, 0.0613),
    (0.1011, -0.0700, 0.0068),
    (-0.2563, 0.1550, -0.0949),
    (0.2516, -0.1043, 0.0361),
    (-0.1445, 0.1604, -0.0081),
    (-0.3025, 0.2824, 0.0404),
    (-0.0886, -0.0132, -0.0394),
    (-0.2553, 0.1014, -0.0037),
    (0.3019, -0.0328, 0.0172),
    (-0.0539, 0.2837, -0.0422),
    (-0.1910, 0.1487, 0.0912),
)


@dataclass(frozen=True)
class ExtendedConfig:
    """Parameters of ``extended``; lengths in m, speeds in m/s, times and windows in s. Windows
    are spans of time, not sample counts, so any frame rate gives the same behaviour (each
    velocity slope still uses at least 3 samples)."""

    name: str = "extended"
    description: str = "walking: a linear prior fitted on real handovers, ended where the hand stops; standing: chest-relative minimum jerk"
    #: OTP - robot = walking_features(...) @ walking_weights, (14, 3): least squares (ridge 10 on all
    #: but the constant) over every frame of the last second before the transfer, dev 0-249
    walking_weights: tuple = WALKING_WEIGHTS
    body_window_s: float = 0.972  # chest velocity slope (about a second: steps sway the chest)
    hand_window_s: float = 0.138  # slope of the hand relative to the chest
    end_window_s: float = 0.072  # slope of the hand for the end test (short: the end is sudden)
    onset_speed_mps: float = 0.4  # relative hand speed towards the robot that starts a reach ...
    onset_frames: int = 2  # ... held this many observations ...
    onset_extension_m: float = 0.2  # ... once the hand is this much farther out than ...
    onset_extension_window_s: float = 0.48  # ... within this span (arm swing: +-0.12 m)
    onset_lookback_s: float = 0.6  # t_0 goes back at most this far ...
    rest_speed_mps: float = 0.15  # ... to the last sample where the hand moved out slower than this
    history_s: float = 1.98  # relative hand history kept for onset and peak
    default_reach_s: float = 0.6  # reach duration before the relative speed peak is seen
    min_before_peak_s: float = 0.1  # no speed peak is taken this soon after t_0
    weight_before_peak: float = 0.25  # the model's share before the peak fixes its end time
    min_progress: float = 0.02  # below this minimum-jerk progress the model gets no weight
    peak_drop_ratio: float = 0.85  # the peak is past when the speed drops below this share of its max
    max_hand_speed_mps: float = 6.0  # a sample implying more is a tracking snap, left out
    max_rejected: int = 3  # more snaps in a row than this: the point really moved
    min_approach_mps: float = 0.2  # below this the person is treated as standing ...
    walking_window_s: float = 0.3  # ... measured over this span
    start_distance_m: float = 2.0  # predictions, and standing reaches, start when the chest is this close
    #: a prediction is withdrawn when the chest goes back out this far (a hesitant person walking
    #: away calls the handover off; a new approach starts a new prediction). Past the start
    #: distance by more than the tracked chest's sway and drift (a few cm)
    withdraw_distance_m: float = 2.2
    # the end of a walking person's reach, all while the hand is within end_near_robot_m of the robot:
    end_near_robot_m: float = 1.1
    end_fast_mps: float = 0.8  # the hand closed in on the predicted point faster than this ...
    end_fast_window_s: float = 0.31  # ... within this span, ...
    end_closing_mps: float = 0.7  # ... and now slower, ...
    end_near_prior_m: float = 0.35  # ... this close to it; or
    end_leave_mps: float = 0.4  # it approaches the robot slower than this (it is on its way past)

    def __post_init__(self) -> None:
        windows = ("body_window_s", "walking_window_s", "hand_window_s", "end_window_s", "onset_extension_window_s",
                   "onset_lookback_s", "history_s", "end_fast_window_s")
        check_bounds(f"extended config {self.name!r}", self, {
            **{w: (0.0 < getattr(self, w) <= 10.0, "in (0, 10] s") for w in windows},
            "default_reach_s": (0.05 <= self.default_reach_s <= 5.0, "in [0.05, 5] s"),
            "peak_drop_ratio": (0.0 < self.peak_drop_ratio < 1.0, "in (0, 1)"),
            "walking_weights": (np.shape(self.walking_weights) == (14, 3) and np.isfinite(self.walking_weights).all(),
                                "14 x 3 finite numbers"),
            "start_distance_m": (0.0 < self.start_distance_m <= 20.0, "in (0, 20] m"),
            "withdraw_distance_m": (self.start_distance_m < self.withdraw_distance_m <= 100.0,
                                    f"in (start_distance_m = {self.start_distance_m:g}, 100] m"),
            "end_near_robot_m": (0.0 < self.end_near_robot_m <= 5.0, "in (0, 5] m"),
            "end_fast_mps": (0.0 < self.end_fast_mps <= 10.0, "in (0, 10] m/s"),
            "end_closing_mps": (0.0 <= self.end_closing_mps < self.end_fast_mps, "in [0, end_fast_mps) m/s"),
            "end_near_prior_m": (0.0 < self.end_near_prior_m <= 2.0, "in (0, 2] m"),
            "onset_frames": (1 <= self.onset_frames <= 100, "in 1..100"),
            "max_rejected": (0 <= self.max_rejected <= 100, "in 0..100"),
            "weight_before_peak": (0.0 <= self.weight_before_peak <= 1.0, "in [0, 1]"),
            "min_progress": (0.0 <= self.min_progress < 1.0, "in [0, 1)"),
        })


def walking_features(robot: np.ndarray, chest: np.ndarray, v_chest: np.ndarray, hand: np.ndarray) -> np.ndarray:
    """What the walking prior is a linear function of, robot frame (m, m/s): 1, chest - robot
    (x, y, z), chest velocity (x, y), hand - robot (x, y, z), and with the arm's extension
    towards the robot e (m, horizontal, hand - chest): e, e², e·(hand - robot). The extension
    says how far the reach has got, so the weight of the hand grows as it nears its goal."""
    c, h = chest - robot, hand - robot
    dist = max(float(np.hypot(c[0], c[1])), 1e-6)
    e = -float((h[0] - c[0]) * c[0] + (h[1] - c[1]) * c[1]) / dist
    return np.array([1.0, c[0], c[1], c[2], v_chest[0], v_chest[1], h[0], h[1], h[2], e, e * e, e * h[0], e * h[1], e * h[2]])


def linear_prior(robot: np.ndarray, chest: np.ndarray, v_chest: np.ndarray, hand: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The walking prior's OTP (robot frame, m): robot + walking_features(...) @ weights (14, 3)."""
    return robot + walking_features(robot, chest, v_chest, hand) @ weights


#: a hand is never farther than this from its chest, horizontally (m): dev and dev-variation
#: files, 99.9th percentile 0.65-0.69 m, at most 0.75 m (a keypoint snap)
ARM_REACH_M = 0.75


class _Track:
    """Recent samples of one point over ``window_s`` (at least ``min_samples`` of them), without
    the ones that jump faster than ``max_speed``."""

    def __init__(self, window_s: float, max_speed: float, max_rejected: int = 3, min_samples: int = 3) -> None:
        self.samples: deque = deque()
        self.window_s, self.min_samples = window_s, min_samples
        self.max_speed = max_speed
        self.max_rejected = max_rejected
        self.rejected = 0
        self.last: np.ndarray | None = None

    def add(self, t: float, x: np.ndarray) -> bool:
        p = x.tolist()
        if self.samples:
            t_prev, *p_prev = self.samples[-1]
            if math.dist(p, p_prev) > self.max_speed * max(t - t_prev, 1e-3):
                self.rejected += 1
                if self.rejected <= self.max_rejected:
                    return False  # a snap: keep the velocity of the points around it
                self.samples.clear()  # not a snap: the track moved for good, start over there
        self.rejected = 0
        self.samples.append((t, *p))
        while len(self.samples) > self.min_samples and self.samples[0][0] < t - self.window_s:
            self.samples.popleft()
        self.last = x
        return True

    def velocity(self) -> np.ndarray:
        return least_squares_velocity(self.samples)


class ExtendedPredictor:
    """Same interface as :class:`otpviz.prediction.otp.OTPPredictor`. Each update: track the
    chest and the chest-relative hand, decide walking or standing, start predicting near the
    robot, then the walking step (prior, end test) or the standing step (onset, peak, minimum
    jerk)."""

    def __init__(self, config: ExtendedConfig, robot_position, human_position) -> None:
        cfg = self.config = config
        self.robot = np.asarray(robot_position, dtype=float)
        self.human = np.asarray(human_position, dtype=float)
        self.walking_weights = np.asarray(cfg.walking_weights, dtype=float)  # (14, 3)
        self.body = _Track(cfg.body_window_s, cfg.max_hand_speed_mps, cfg.max_rejected)
        # walking or standing is decided on the last moments: a person who walks up and stops
        # before reaching is standing by the time the reach starts
        self.recent_body = _Track(cfg.walking_window_s, cfg.max_hand_speed_mps, cfg.max_rejected)
        self.rel = _Track(cfg.hand_window_s, cfg.max_hand_speed_mps, cfg.max_rejected)
        self.hand = _Track(cfg.end_window_s, cfg.max_hand_speed_mps, cfg.max_rejected)
        self.closing: deque = deque()  # (t, the hand's closing speed on the prediction, m/s)
        self.chest_seen = False  # the body track has given a chest
        self.rel_history: deque = deque()  # (t, relative hand, relative speed)
        self.t_last = -math.inf
        self.dt = 0.0  # the latest observation interval, s
        self.t0: float | None = None
        self.x0_rel: np.ndarray | None = None
        self.reach_chest: np.ndarray | None = None  # the chest at a standing reach's onset
        self.tf: float | None = None
        self.started: float | None = None
        self.peak_done = False
        self.max_speed = 0.0
        self.onset_run = 0
        self.phase = Phase.IDLE
        self.last: PredictionStep | None = None

    def update(self, t: float, hand_position, body_position=None) -> PredictionStep:
        t, hand = check_observation(t, hand_position, self.t_last)
        self.dt, self.t_last = (t - self.t_last if math.isfinite(self.t_last) else 0.0), t
        c, v_c, rel, v_rel = self._observe(t, hand, self._chest(body_position, hand))
        if self.phase is Phase.ENDED:
            # an ended prediction is held until the person goes away, as one that stands
            self.last = self._withdrawn(t, c) or held_step(self.last, t)
            return self.last
        speed_rel = float(np.linalg.norm(v_rel))
        walking = self._approach(c, self.recent_body.velocity()) >= self.config.min_approach_mps
        events: list[Event] = []
        near = self._to_robot(c)[1] < self.config.start_distance_m
        if self.started is None and near:
            self.started = t
            events.append(Event.INTENT)
        elif self.started is not None and self._gone_away(c):
            self._withdraw()
            events.append(Event.WITHDRAWN)
        if walking:
            prior, weight, dynamic, integrated = self._walking_step(hand, c, v_c, events)
        else:
            self._track_reach(t, c, v_rel, speed_rel, near, events)
            prior, weight, dynamic, integrated = self._standing_step(t, c, v_c, rel, events)
        if self.phase is not Phase.ENDED:
            self.phase = Phase.BLENDING if self.t0 is not None else Phase.FIXATION
        if self.started is None:
            self.last = PredictionStep(t=t, phase=Phase.IDLE, speed_mps=speed_rel, events=tuple(events))
            return self.last
        self.last = PredictionStep(
            t=t, phase=self.phase, static=prior, dynamic=dynamic, integrated=integrated, weight=weight,
            t0=self.started, ts=self.t0, tf=self.tf, speed_mps=speed_rel, events=tuple(events),
            spread=self._spread(walking), time_to_transfer_s=self._time_to_transfer(),
        )
        return self.last

    def coast(self, t: float, body_position=None) -> PredictionStep:
        """The step in force at ``t`` (s), a frame where the hand is not seen: the last one held,
        without its events (the walking end looks at the hand).

        The chest, if tracked, still feeds its tracks: a person whose hand is out of sight walks
        on, and the next step must know where they are (dev-variation renders: a hand hidden while
        the person came within ``start_distance_m`` left the prediction idle on an old chest).

        A standing person's reach past its speed peak still ends at t_f, at its last dynamic
        estimate, if the hand was last seen near the robot: a hand lost in the final approach has
        mostly gone out of view beside the robot, where it hands over. Farther out the reach is
        held, not abandoned: nothing says it stopped short. A chest gone back out past
        ``withdraw_distance_m`` withdraws the prediction, as on a frame with the hand seen."""
        self._add_chest(t, self._chest(body_position))
        withdrawn = self._withdrawn(t, self.body.last)
        if withdrawn is not None:
            return withdrawn
        step = held_step(self.last, t)
        if (self.phase is Phase.ENDED or self.t0 is None or not self.peak_done or t < self.tf
                or self.last.dynamic is None or not self._near_robot(self.hand.last)):
            return step
        self.phase = Phase.ENDED
        self.last = replace(step, phase=Phase.ENDED, integrated=self.last.dynamic.copy(), weight=1.0,
                            events=(Event.END_TIME,))
        return self.last

    def _spread(self, walking: bool) -> np.ndarray | None:
        """The 90 % region's half-axes around this step's prediction (m); extended gives none."""
        return None

    def _time_to_transfer(self) -> float | None:
        """This step's estimate of the time left to the transfer (s); extended makes none."""
        return None

    # -- steps -------------------------------------------------------------------------------

    def _chest(self, body_position, hand: np.ndarray | None = None) -> np.ndarray | None:
        """The chest this step: the body track's; while that is lost, None (the tracks keep the
        last one and its velocity) unless the last one is out of reach of ``hand``, the hand seen
        now: then the nearest point within ``ARM_REACH_M`` of it, horizontally (a person whose
        torso left the view reaches in; the chest they were last seen at is stale). Before the
        body track has given one, the annotated initial position."""
        chest = body_point(body_position)
        if chest is not None:
            self.chest_seen = True
            return chest
        if not self.chest_seen:
            return self.human
        held = self.body.last
        if hand is None or held is None:
            return None
        off = held[:2] - hand[:2]
        d = float(np.linalg.norm(off))
        if d <= ARM_REACH_M:
            return None
        return np.array([*(hand[:2] + off * (ARM_REACH_M / d)), held[2]])

    def _add_chest(self, t: float, chest: np.ndarray | None) -> None:
        """Feed the chest tracks (None: lost, they keep the last): on every frame, the hand seen or not."""
        if chest is not None:
            self.body.add(t, chest)
            self.recent_body.add(t, chest)

    def _observe(self, t: float, hand: np.ndarray, chest: np.ndarray | None):
        """Feed the tracks; (chest, its horizontal velocity, relative hand, its velocity)."""
        self.hand.add(t, hand)
        self._add_chest(t, chest)
        c = self.body.last
        v_c = self.body.velocity()
        v_c[2] = 0.0
        # during a standing person's reach the chest stands still: the hand is taken relative
        # to where it was at the onset (a tracked chest shifts when the arm hides the torso)
        self.rel.add(t, hand - (c if self.reach_chest is None else self.reach_chest))
        rel, v_rel = self.rel.last, self.rel.velocity()
        push_window(self.rel_history, (t, rel, float(np.linalg.norm(v_rel))), self.config.history_s)
        return c, v_c, rel, v_rel

    def _walking_step(self, hand, c, v_c, events):
        """(prior, weight, dynamic, integrated) for a walking person: the linear prior, and the
        hand itself once the end test fires. The reach model is for standing people."""
        self._abandon_reach()
        prior = self._walking_prior(hand, c, v_c)
        integrated = prior
        if self.started is not None and self._walking_end(hand, prior):
            self.phase, integrated = Phase.ENDED, hand.copy()
            events.append(Event.END_TIME)
        return prior, 0.0, None, integrated

    def _walking_prior(self, hand: np.ndarray, c: np.ndarray, v_c: np.ndarray) -> np.ndarray:
        """The OTP a walking person's reach heads for (robot frame, m): the linear prior."""
        return linear_prior(self.robot, c, v_c, hand, self.walking_weights)

    def _track_reach(self, t, c, v_rel, speed_rel, near, events) -> None:
        """A standing person's reach: its onset (t_0), then its relative speed peak (t_f). ``near``:
        the chest is within ``start_distance_m`` of the robot; farther away the hand swinging as
        the person walks past is not a reach to the robot."""
        cfg = self.config
        u, _ = self._frame(c)
        if self.t0 is None:
            toward = float(v_rel[:2] @ u)
            ext = [float(h[1][:2] @ u) for h in self.rel_history if h[0] >= t - cfg.onset_extension_window_s]
            reaching = toward > cfg.onset_speed_mps and ext[-1] - min(ext) > cfg.onset_extension_m
            self.onset_run = self.onset_run + 1 if (reaching and near and len(self.rel.samples) >= 3) else 0
            if self.onset_run >= cfg.onset_frames:
                self._start_reach(t, u)
                events.append(Event.DYNAMIC_USABLE)
        elif not self.peak_done:
            self.max_speed = max(self.max_speed, speed_rel)
            if speed_rel < cfg.peak_drop_ratio * self.max_speed and t - self.t0 > cfg.min_before_peak_s:
                self.peak_done = True
                t_peak = max(self.rel_history, key=lambda h: h[2] if h[0] >= self.t0 else -1)[0]
                self.tf = max(t_peak + (t_peak - self.t0), t + self.dt)
                events.append(Event.PEAK)

    def _standing_step(self, t, c, v_c, rel, events):
        """(prior, weight, dynamic, integrated) for a standing person: half-way between robot and
        chest, blended with minimum jerk on the chest-relative hand once a reach has started."""
        cfg = self.config
        if self.t0 is None:
            prior = 0.5 * (self.robot + c)
            return prior, 0.0, None, prior
        prior = 0.5 * (self.robot + self.reach_chest)
        if not self.peak_done:  # no end before the speed peak says when the reach ends
            self.tf = max(self.tf, t + self.dt)
        s = min((t - self.t0) / (self.tf - self.t0), 1.0)
        prog = minjerk_progress(s)
        rel_f = self.x0_rel + (rel - self.x0_rel) / max(prog, 1e-3)
        dynamic = self.reach_chest + rel_f
        weight = s if self.peak_done else min(s, cfg.weight_before_peak)
        if prog < cfg.min_progress:
            weight = 0.0
        integrated = weight * dynamic + (1 - weight) * prior
        if t >= self.tf and not self._near_robot(self.hand.last):
            # a hesitant person's arm swing, a step back or a reach stopped short: no transfer
            # happens out there, so the prediction goes on and a new reach can start
            self._abandon_reach()
            events.append(Event.ABANDONED)
            return self._standing_step(t, c, v_c, rel, events)  # the prior of a person before a reach
        if t >= self.tf:
            self.phase = Phase.ENDED
            integrated = dynamic
            events.append(Event.END_TIME)
        return prior, weight, dynamic, integrated

    def _abandon_reach(self) -> None:
        self.t0 = self.x0_rel = self.reach_chest = self.tf = None
        self.peak_done, self.onset_run, self.max_speed = False, 0, 0.0

    def _withdrawn(self, t: float, chest: np.ndarray | None) -> PredictionStep | None:
        """The step withdrawing the prediction, standing or ended, if the chest has gone back out
        past ``withdraw_distance_m``; else None. A person who walks away after a reach ended (a
        hesitant one who stopped short, or one who handed over and left) is no longer handing
        over there; a new approach starts a new prediction."""
        if self.started is None or chest is None or not self._gone_away(chest):
            return None
        self._withdraw()
        self.last = PredictionStep(t=t, phase=Phase.IDLE, events=(Event.WITHDRAWN,))
        return self.last

    def _gone_away(self, chest: np.ndarray) -> bool:
        """Whether the chest (robot frame, m) is back out past ``withdraw_distance_m``."""
        return self._to_robot(chest)[1] > self.config.withdraw_distance_m

    def _withdraw(self) -> None:
        """The person went back out past ``withdraw_distance_m``: no prediction until they come
        within ``start_distance_m`` again (the tracks and what they learnt of the person stay)."""
        self._abandon_reach()
        self.started, self.phase = None, Phase.IDLE

    # -- pieces ------------------------------------------------------------------------------

    def _frame(self, chest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal unit vectors: chest -> robot, and left of it."""
        d = self.robot[:2] - chest[:2]
        n = float(np.linalg.norm(d))
        u = d / n if n > 1e-6 else np.array([0.0, -1.0])
        return u, np.array([-u[1], u[0]])

    def _approach(self, c: np.ndarray, v_c: np.ndarray) -> float:
        """How fast the chest approaches the robot (m/s, horizontal)."""
        rel = c[:2] - self.robot[:2]
        return -float(v_c[:2] @ rel) / max(float(np.linalg.norm(rel)), 1e-6)

    def _walking_end(self, hand: np.ndarray, prediction: np.ndarray) -> bool:
        """The transfer is now: the hand closed in fast on the predicted point and slows down
        near it, or it no longer approaches the robot. Only near the robot."""
        cfg = self.config
        v = self.hand.velocity()
        to_otp = prediction - hand
        dist = float(np.linalg.norm(to_otp))
        push_window(self.closing, (self.t_last, float(v @ to_otp) / max(dist, 1e-6)), cfg.end_fast_window_s)
        to_robot, near = self._to_robot(hand)
        if near > cfg.end_near_robot_m or len(self.hand.samples) < 3:
            return False
        closing = self.closing[-1][1]
        fastest = max(c for _, c in self.closing)
        stopped = closing < cfg.end_closing_mps and fastest > cfg.end_fast_mps and dist < cfg.end_near_prior_m
        # either way only after a reach: a person slowing down to stop has not handed over
        reached = fastest > cfg.end_fast_mps
        return stopped or (reached and float(v[:2] @ to_robot) / near < cfg.end_leave_mps)

    def _to_robot(self, point: np.ndarray) -> tuple[np.ndarray, float]:
        """The horizontal offset from ``point`` (robot frame, m) to the robot, and its length (m)."""
        to_robot = self.robot[:2] - point[:2]
        return to_robot, float(np.linalg.norm(to_robot))

    def _near_robot(self, hand: np.ndarray) -> bool:
        """Whether ``hand`` (robot frame, m) is within ``end_near_robot_m`` of the robot, horizontally."""
        return self._to_robot(hand)[1] <= self.config.end_near_robot_m

    def _start_reach(self, t: float, u: np.ndarray) -> None:
        """t_0 and x_0 go back to the last sample, within ``onset_lookback_s``, where the hand was
        not yet moving out (relative speed towards the robot below ``rest_speed_mps``)."""
        cfg = self.config
        recent = [h for h in self.rel_history if h[0] >= t - cfg.onset_lookback_s]
        onset = recent[0]
        for prev, h in zip(reversed(recent[:-1]), reversed(recent[1:])):
            dt = h[0] - prev[0]
            if float((h[1][:2] - prev[1][:2]) @ u) / dt < cfg.rest_speed_mps:
                onset = prev
                break
        self.t0, self.x0_rel = onset[0], onset[1].copy()
        self.reach_chest = self.body.last.copy()
        self.tf = max(self.t0 + cfg.default_reach_s, t + self.dt)
        self.max_speed = 0.0
