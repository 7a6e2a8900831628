"""OTP prediction of the paper (Sect. 2.2): a static OTP half-way between robot and human,
blended with a dynamic OTP from the inverted minimum-jerk model, with the three features.

All positions are in the robot frame (z up, y from the robot towards the human), meters; times
in seconds. The predictor is strictly causal: each step uses only the observations so far.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from otpviz.bounds import check_bounds
from otpviz.kinematics import least_squares_velocity, push_window
from otpviz.prediction.minjerk import integrate, invert_minjerk, weight_linear, weight_quadratic
from otpviz.types import Event, Phase, PredictionStep


@dataclass(frozen=True)
class PredictorConfig:
    """One feature combination plus every threshold the paper leaves open (METHOD.md defaults)."""

    name: str = "paper"
    description: str = ""
    initial_fixation: bool = True  # Feature 1
    linear_weights: bool = True  # Feature 2 (else quadratic)
    end_time_update: bool = True  # Feature 3
    #: expected reach duration t_f - t_0 before any update, s (Basili et al.: 1.24 +- 0.28 s)
    default_duration_s: float = 1.24
    #: velocity = least-squares slope over the samples of this latest span, s (5 samples at 30 Hz);
    #: spans, not sample counts, so that any frame rate behaves the same
    velocity_window_s: float = 0.14
    #: intent: speed towards the robot (-v_y) above this, m/s ...
    intent_speed_mps: float = 0.5
    #: ... with |v_x| and |v_z| below this share of it ...
    intent_lateral_ratio: float = 0.5
    #: ... held this long, s (3 consecutive samples at 30 Hz)
    intent_s: float = 0.06
    #: interaction space = box spanned by robot and human positions grown by these margins (x, y, z), m
    interaction_margin_m: tuple[float, float, float] = (0.5, 0.15, 0.4)
    #: peak detection: speed must have exceeded this, m/s ...
    peak_min_speed_mps: float = 1.5
    #: ... and then dropped below this share of its running maximum
    peak_drop_ratio: float = 0.8
    #: end when the hand moves away from the robot (+v_y) this long, s (3 samples at 30 Hz) ...
    away_s: float = 0.06
    #: ... and is this much farther (y) than its closest approach, m
    away_distance_m: float = 0.10

    def __post_init__(self) -> None:
        m = self.interaction_margin_m
        check_bounds(f"predictor config {self.name!r}", self, {
            "default_duration_s": (0.05 <= self.default_duration_s <= 10.0, "in [0.05, 10] s"),
            "velocity_window_s": (0.01 <= self.velocity_window_s <= 5.0, "in [0.01, 5] s"),
            "intent_speed_mps": (0.0 < self.intent_speed_mps <= 10.0, "in (0, 10] m/s"),
            "intent_lateral_ratio": (0.0 < self.intent_lateral_ratio <= 10.0, "in (0, 10]"),
            "intent_s": (0.0 <= self.intent_s <= 5.0, "in [0, 5] s"),
            "interaction_margin_m": (len(m) == 3 and all(0.0 <= v <= 5.0 for v in m), "3 values x/y/z, each in [0, 5] m"),
            "peak_min_speed_mps": (0.0 <= self.peak_min_speed_mps <= 20.0, "in [0, 20] m/s"),
            "peak_drop_ratio": (0.0 < self.peak_drop_ratio < 1.0, "in (0, 1)"),
            "away_s": (0.0 <= self.away_s <= 5.0, "in [0, 5] s"),
            "away_distance_m": (0.0 <= self.away_distance_m <= 5.0, "in [0, 5] m"),
        })


#: a velocity window counts as full when its samples span this much less than it (the sampling
#: jitter of timestamps rounded to 0.1 ms: 5 samples at 30 Hz span 0.1333 s of the 0.14 s window)
VELOCITY_SPAN_SLACK_S = 0.01


def check_observation(t, hand_position, t_last: float) -> tuple[float, np.ndarray]:
    """(t, hand) as float and 3-vector; ValueError unless finite and later than ``t_last`` (s)."""
    t = float(t)
    x = np.asarray(hand_position, dtype=float)
    # plain-float checks: this runs on every frame of every configuration
    if x.shape != (3,) or not all(map(math.isfinite, (t, *x.tolist()))):
        raise ValueError(f"hand observation at t={t!r} is not a finite 3-vector")
    if t <= t_last:
        raise ValueError(f"observation times must increase: {t} after {t_last}")
    return t, x


def held_step(last: PredictionStep | None, t: float) -> PredictionStep:
    """``last`` (None: no step yet) as it stands at ``t`` (s) with no new observation: its events
    were at its own time, and an ended reach has no time left."""
    if last is None:
        return PredictionStep(t=t, phase=Phase.IDLE)
    ttt = None if last.phase is Phase.ENDED else last.time_to_transfer_s
    return replace(last, t=t, events=(), time_to_transfer_s=ttt)


def _finite_vec3(v, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise ValueError(f"{what} must be a finite 3-vector (m), got {v!r}")
    return a


def body_point(v) -> np.ndarray | None:
    """A tracked body position as a 3-vector (m), or None where the body is lost: None, NaN or not
    a 3-vector."""
    a = None if v is None else np.asarray(v, dtype=float)
    return a if a is not None and a.shape == (3,) and np.isfinite(a).all() else None


def interaction_space(
    robot_m: np.ndarray, human_m: np.ndarray, margin_m: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box (lo, hi) spanned by robot and human positions, grown by ``margin_m``."""
    margin = np.asarray(margin_m, dtype=float)
    return np.minimum(robot_m, human_m) - margin, np.maximum(robot_m, human_m) + margin


def static_otp(robot_m: np.ndarray, human_m: np.ndarray) -> np.ndarray:
    """Half-way between robot and human (their chest positions, so z is the mid chest height)."""
    return 0.5 * (np.asarray(robot_m, dtype=float) + np.asarray(human_m, dtype=float))


class OTPPredictor:
    """Feed one hand observation at a time with :meth:`update`; get a :class:`PredictionStep`.

    ``robot_position`` is the robot's chest and ``human_position`` the human's chest at the
    start of the session (robot frame, m); they span the interaction space. The static OTP is
    half-way between the robot and the human's chest at the handover start t_0: the latest finite
    ``body_position`` passed up to t_0 when the caller tracks the body (a body track lost at t_0
    keeps its last chest, as ``extended``'s does), else ``human_position``. (On the dev set of
    real walking handovers this reproduces the figures quoted for a straightforward
    implementation; the initial position alone scores lower.)
    """

    def __init__(self, config: PredictorConfig, robot_position, human_position) -> None:
        self.config = config
        self.robot = _finite_vec3(robot_position, "robot position")
        self.human = _finite_vec3(human_position, "human position")
        self.space_lo, self.space_hi = interaction_space(self.robot, self.human, config.interaction_margin_m)
        self._samples: deque[tuple[float, float, float, float]] = deque()
        self._intent_since: float | None = None  # since when the intent condition holds
        self.phase = Phase.IDLE
        self.t0: float | None = None
        self.x0: np.ndarray | None = None
        self.ts: float | None = None
        self.tf: float | None = None
        self.static: np.ndarray | None = None
        self._peak_done = False
        self._max_speed = 0.0
        self._min_y = np.inf
        self._away_since: float | None = None
        self._last: PredictionStep | None = None
        self._body: np.ndarray | None = None  # the latest finite body_position given

    # -- public ------------------------------------------------------------------------------

    def start(self, t0: float, x0, body_position=None) -> None:
        """Begin a reach at ``t0`` (s) from hand position ``x0`` (m), the human's chest being at
        ``body_position`` (m, None = ``human_position``): what intent detection does; public so
        a caller with its own intent detector (or a test) can set it."""
        cfg = self.config
        human = self.human if body_position is None else _finite_vec3(body_position, "body position")
        self.phase = Phase.FIXATION if cfg.initial_fixation else Phase.BLENDING
        self.t0 = float(t0)
        self.x0 = np.asarray(x0, dtype=float).copy()
        self.tf = self.t0 + cfg.default_duration_s
        self.ts = None if cfg.initial_fixation else self.t0
        self.static = static_otp(self.robot, human)

    def update(self, t: float, hand_position, body_position=None) -> PredictionStep:
        """One hand observation: time ``t`` (s, strictly increasing), position (robot frame, m).
        ``body_position``: the human's chest (m), if tracked; the latest one is used once, at t_0."""
        t, x = check_observation(t, hand_position, self._samples[-1][0] if self._samples else -math.inf)
        body = body_point(body_position)
        if body is not None:
            self._body = body
        sample = (t, *x.tolist())
        push_window(self._samples, sample, self.config.velocity_window_s)
        v = least_squares_velocity(self._samples)
        speed = math.hypot(*v.tolist())

        if self.phase is Phase.ENDED:
            step = replace(self._last, t=t, speed_mps=speed, events=())
            self._last = step
            return step

        events: list[Event] = []
        if self.phase is Phase.IDLE:
            if not self._intent(v):
                self._last = PredictionStep(t=t, phase=Phase.IDLE, speed_mps=speed)
                return self._last
            self.start(t, x, self._body)
            events.append(Event.INTENT)
            if self.ts is not None:
                events.append(Event.DYNAMIC_USABLE)
        return self._predict(t, x, v, speed, events)

    def coast(self, t: float, body_position=None) -> PredictionStep:
        """The step in force at ``t`` (s), a frame where the hand is not seen: the last one held
        (minimum jerk needs the hand to say where the reach ends), without its events. The body,
        if tracked, is kept as :meth:`update` keeps it."""
        body = body_point(body_position)
        if body is not None:
            self._body = body
        return held_step(self._last, t)

    # -- internals ---------------------------------------------------------------------------

    def _intent(self, v: np.ndarray) -> bool:
        cfg = self.config
        towards = -v[1]
        lateral_limit = cfg.intent_lateral_ratio * towards
        t = self._samples[-1][0]
        ok = (
            len(self._samples) >= 2
            and t - self._samples[0][0] >= cfg.velocity_window_s - VELOCITY_SPAN_SLACK_S
            and towards > cfg.intent_speed_mps
            and abs(v[0]) < lateral_limit
            and abs(v[2]) < lateral_limit
        )
        self._intent_since = (t if self._intent_since is None else self._intent_since) if ok else None
        return self._intent_since is not None and t - self._intent_since >= cfg.intent_s

    def _predict(self, t: float, x: np.ndarray, v: np.ndarray, speed: float, events: list[Event]) -> PredictionStep:
        cfg = self.config
        if cfg.end_time_update and not self._peak_done:
            self._max_speed = max(self._max_speed, speed)
            if self._max_speed > cfg.peak_min_speed_mps and speed < cfg.peak_drop_ratio * self._max_speed:
                self._peak_done = True
                self.tf = t + (t - self.t0)
                events.append(Event.PEAK)

        dynamic = invert_minjerk(x, self.x0, t, self.t0, self.tf)
        if self.ts is None and dynamic is not None and self._inside_space(dynamic):
            self.ts = t
            self.phase = Phase.BLENDING
            events.append(Event.DYNAMIC_USABLE)

        if self.ts is None or dynamic is None:
            weight, integrated = 0.0, self.static
        else:
            wfun = weight_linear if cfg.linear_weights else weight_quadratic
            weight = wfun(t, self.ts, self.tf)
            integrated = integrate(weight, dynamic, self.static)

        if t >= self.tf:
            self.phase = Phase.ENDED
            events.append(Event.END_TIME)
        elif self._moving_away(x, v):
            self.phase = Phase.ENDED
            events.append(Event.END_AWAY)

        step = PredictionStep(
            t=t,
            phase=self.phase,
            static=self.static,
            dynamic=dynamic,
            integrated=integrated,
            weight=weight,
            t0=self.t0,
            ts=self.ts,
            tf=self.tf,
            speed_mps=speed,
            events=tuple(events),
        )
        self._last = step
        return step

    def _inside_space(self, p: np.ndarray) -> bool:
        return bool(np.all(p >= self.space_lo) and np.all(p <= self.space_hi))

    def _moving_away(self, x: np.ndarray, v: np.ndarray) -> bool:
        cfg = self.config
        self._min_y = min(self._min_y, float(x[1]))
        t = self._samples[-1][0]
        self._away_since = (t if self._away_since is None else self._away_since) if v[1] > 0.0 else None
        return self._away_since is not None and t - self._away_since >= cfg.away_s and x[1] > self._min_y + cfg.away_distance_m
