"""The paper's evaluation protocol (Sect. 3), plus lead-time accuracy.

Errors are per-axis absolute differences (m) between the integrated OTP and the reference OTP,
robot frame. A motion's "movement" runs from the detected intent t_0 to the reference transfer
time T; the prediction "in force" at a time is the latest output at or before it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from otpviz.types import Phase, PredictionStep

COARSE_BOX_M = np.array([0.20, 0.35, 0.35])  # x, y, z
FINE_BOXES_M = (0.10, 0.15)  # tolerance on every axis at the end, m
LEAD_TIMES_S = (0.2, 0.5)
#: the dashboard's curves: the movement from t_0 to the transfer in percent, and lead times (s)
MOVEMENT_PCT = np.arange(0, 101, 5)
LEAD_CURVE_S = np.round(np.arange(0.0, 1.001, 0.1), 3)
_EPS_S = 1e-6  # timestamps in the data are rounded to 0.1 ms
#: an end within this of the transfer (s) is on time: a hand at the dev set's 1.4 m/s moves 14 cm in it
END_ON_TIME_S = 0.1


@dataclass
class Trace:
    """Per-frame outputs of one predictor on one motion."""

    t: np.ndarray  # (N,) s
    integrated: np.ndarray  # (N, 3) m, NaN where no prediction is in force
    t0: float | None  # detected intent of the scored prediction
    first: int | None  # index of the scored prediction's first output
    end: int | None  # index of its step that ended it (or of its last output)
    #: (N, 3) m, the 90 % region's half-axes (PredictionStep.spread); None from predictors without
    spread: np.ndarray | None = None
    ended: bool = False  # whether the prediction ended (at ``end``) before the motion did
    restarts: int = 0  # predictions withdrawn before this one started

    @classmethod
    def from_steps(cls, steps: list[PredictionStep]) -> Trace:
        """The outputs of ``steps``; the prediction scored is the last one started: a predictor
        that withdraws its prediction, standing or ended (back to no output, the person went away),
        and starts again is scored on the prediction that runs into the transfer, from its own t_0."""
        t = np.array([s.t for s in steps], dtype=float)
        integrated = np.full((len(steps), 3), np.nan)
        spread = None
        first = end = None
        t0 = None
        restarts = 0
        for k, s in enumerate(steps):
            if s.integrated is None:
                continue
            integrated[k] = s.integrated
            if s.spread is not None:
                if spread is None:
                    spread = np.full((len(steps), 3), np.nan)
                spread[k] = s.spread
            if first is None or steps[k - 1].integrated is None:  # a prediction starts, ended ones before it or not
                restarts += first is not None
                first, t0, end = k, s.t0, None
            if end is None and s.phase is Phase.ENDED:
                end = k
        ended = end is not None
        if first is not None and end is None:
            end = max(k for k in range(first, len(steps)) if steps[k].integrated is not None)
        return cls(t=t, integrated=integrated, t0=t0, first=first, end=end, spread=spread, ended=ended,
                   restarts=restarts)

    def spread_hits(self, reference_otp: np.ndarray) -> tuple[int, int]:
        """(frames whose 90 % region holds the reference, frames with a region), from the first
        output to the end; (0, 0) without spreads."""
        if self.spread is None or self.first is None:
            return 0, 0
        span = slice(self.first, self.end + 1)
        h = self.spread[span]
        has = np.isfinite(h).all(axis=1) & (h > 0).all(axis=1)
        r2 = (((self.integrated[span][has] - reference_otp) / h[has]) ** 2).sum(axis=1)
        return int((r2 <= 1.0).sum()), int(has.sum())


@dataclass
class MotionScore:
    """One configuration's figures on one motion (errors in m, fractions of the movement)."""

    name: str
    config: str
    t0: float | None
    end_time: float | None
    end_error: np.ndarray | None  # (3,) at the prediction's end
    max_error: np.ndarray | None  # (3,) over the whole prediction
    convergence: dict[float, float | None]  # box (m) -> earliest fraction, None = never
    lead: dict[float, dict[float, bool]]  # lead time (s) -> box (m) -> inside
    #: per-axis error (m) in force at each MOVEMENT_PCT of the movement, NaN before any output
    movement_error: np.ndarray | None = None
    #: inside the 10 / 15 cm box at each LEAD_CURVE_S before the transfer, (L, 2) bool
    lead_hits: np.ndarray | None = None
    #: what the dashboard shows of the motion: the predictor's outputs, the hand it was fed
    #: ((N, 3) m, NaN where the tracker lost it) and the reference OTP
    trace: Trace | None = None
    hand: np.ndarray | None = None
    reference_otp: np.ndarray | None = None
    #: (frames whose predicted 90 % region held the reference, frames with a region)
    spread_hits: tuple[int, int] = (0, 0)
    #: when the prediction ended less the transfer time (s; negative: early), None if it never did
    end_lag_s: float | None = None

    @property
    def in_coarse_axes(self) -> np.ndarray:
        if self.max_error is None:
            return np.zeros(3, dtype=bool)
        return self.max_error <= COARSE_BOX_M

    @property
    def in_coarse(self) -> bool:
        return bool(self.in_coarse_axes.all())

    def end_inside(self, box_m: float) -> bool:
        return self.end_error is not None and bool(np.all(self.end_error <= box_m))


def convergence_fraction(
    t: np.ndarray, inside: np.ndarray, t0: float | None, transfer_time: float
) -> float | None:
    """Earliest fraction of the movement [t0, T] after which ``inside`` holds at every frame up
    to the one in force at T; None if it never does (or the movement never started)."""
    if t0 is None or transfer_time - t0 <= _EPS_S:
        return None
    idx = np.nonzero((t >= t0 - _EPS_S) & (t <= transfer_time + _EPS_S))[0]
    if idx.size == 0 or not inside[idx[-1]]:
        return None
    outside = idx[~inside[idx]]
    j = idx[0] if outside.size == 0 else outside[-1] + 1
    return float(np.clip((t[j] - t0) / (transfer_time - t0), 0.0, 1.0))


def in_force_index(t: np.ndarray, at: float) -> int | None:
    """Index of the latest frame at or before time ``at`` (s)."""
    k = int(np.searchsorted(t, at + _EPS_S, side="right")) - 1
    return k if k >= 0 else None


def score_motion(
    name: str, config: str, trace: Trace, reference_otp: np.ndarray, transfer_time: float,
    hand: np.ndarray | None = None,
) -> MotionScore:
    """Apply the protocol to one trace against the reference OTP and transfer time T (s);
    ``hand`` (N, 3), the hand the predictor was fed, travels with the score for the dashboard."""
    err = np.abs(trace.integrated - reference_otp)  # NaN where no prediction
    has = np.isfinite(err).all(axis=1)
    boxes = FINE_BOXES_M
    inside = {b: has & np.all(np.nan_to_num(err, nan=np.inf) <= b, axis=1) for b in boxes}
    if trace.first is None:
        return MotionScore(
            name=name, config=config, t0=None, end_time=None, end_error=None, max_error=None,
            convergence={b: None for b in boxes},
            lead={L: {b: False for b in boxes} for L in LEAD_TIMES_S},
            trace=trace, hand=hand, reference_otp=np.asarray(reference_otp, float),
        )
    span = err[trace.first : trace.end + 1]
    at = [in_force_index(trace.t, trace.t0 + p / 100.0 * (transfer_time - trace.t0)) for p in MOVEMENT_PCT]
    movement_error = np.array([err[k] if k is not None else np.full(3, np.nan) for k in at])
    before = [in_force_index(trace.t, transfer_time - L) for L in LEAD_CURVE_S]
    lead_hits = np.array([[k is not None and bool(inside[b][k]) for b in boxes] for k in before])
    lead = {}
    for L in LEAD_TIMES_S:
        k = in_force_index(trace.t, transfer_time - L)
        lead[L] = {b: bool(k is not None and inside[b][k]) for b in boxes}
    return MotionScore(
        name=name,
        config=config,
        t0=trace.t0,
        end_time=float(trace.t[trace.end]),
        end_error=err[trace.end],
        max_error=span.max(axis=0),
        convergence={b: convergence_fraction(trace.t, inside[b], trace.t0, transfer_time) for b in boxes},
        lead=lead,
        movement_error=movement_error,
        lead_hits=lead_hits,
        trace=trace, hand=hand, reference_otp=np.asarray(reference_otp, float),
        spread_hits=trace.spread_hits(np.asarray(reference_otp, float)),
        end_lag_s=float(trace.t[trace.end]) - transfer_time if trace.ended else None,
    )


def _frac(flags) -> float | None:
    flags = list(flags)
    return float(np.mean(flags)) if flags else None


def summarize(scores: list[MotionScore]) -> dict:
    """Aggregate one configuration's motion scores into the figures of the eval table / JSON."""
    n = len(scores)
    coarse = np.array([s.in_coarse_axes for s in scores]).reshape(n, 3)
    out: dict = {
        "coarse_box": {
            "x": _frac(coarse[:, 0]),
            "y": _frac(coarse[:, 1]),
            "z": _frac(coarse[:, 2]),
            "all": _frac(coarse.all(axis=1)),
        }
    }
    for b in FINE_BOXES_M:
        out[f"end_{round(b * 100)}cm"] = _frac(s.end_inside(b) for s in scores)
    for b in FINE_BOXES_M:
        conv = [s.convergence[b] for s in scores]
        cm = round(b * 100)
        out[f"converged_{cm}cm"] = _frac(c is not None for c in conv)
        out[f"convergence_{cm}cm_median"] = float(np.median([1.0 if c is None else c for c in conv])) if conv else None
    ends = np.array([s.end_error for s in scores if s.end_error is not None]).reshape(-1, 3)
    out["end_error_median"] = {
        axis: (float(np.median(ends[:, i])) if len(ends) else None) for i, axis in enumerate("xyz")
    }
    out["lead"] = {
        f"{L:g}": {f"in_{round(b * 100)}cm": _frac(s.lead[L][b] for s in scores) for b in FINE_BOXES_M}
        for L in LEAD_TIMES_S
    }
    lags = [s.end_lag_s for s in scores]
    ended = [lag for lag in lags if lag is not None]
    out["end_timing"] = {
        "on_time": _frac(lag is not None and abs(lag) <= END_ON_TIME_S + _EPS_S for lag in lags),
        "early": _frac(lag is not None and lag < -END_ON_TIME_S - _EPS_S for lag in lags),
        "late": _frac(lag is not None and lag > END_ON_TIME_S + _EPS_S for lag in lags),
        "never": _frac(lag is None for lag in lags),
        "lag_median_s": float(np.median(ended)) if ended else None,
        # scored from a later start: the person went away after the prediction began
        "withdrawn": _frac(s.trace is not None and s.trace.restarts > 0 for s in scores),
    }
    inside, frames = (sum(s.spread_hits[i] for s in scores) for i in (0, 1))
    # of all frames of all motions: how often the predicted 90 % region held the reference
    out["spread_coverage_90"] = inside / frames if frames else None
    return out


def motion_record(score: MotionScore) -> dict:
    """One motion's row of the eval JSON (errors in m; null where undefined)."""

    def vec(v):
        return None if v is None else [round(float(x), 4) for x in v]

    def frac(f):
        return None if f is None else round(f, 4)

    return {
        "name": score.name,
        "config": score.config,
        "t0": None if score.t0 is None else round(score.t0, 4),
        "end_lag_s": None if score.end_lag_s is None else round(score.end_lag_s, 4),
        "withdrawn": 0 if score.trace is None else score.trace.restarts,
        "end_error": vec(score.end_error),
        "in_coarse": score.in_coarse,
        "convergence_10cm": frac(score.convergence[0.10]),
        "convergence_15cm": frac(score.convergence[0.15]),
        "lead": {f"{L:g}": {f"in_{round(b * 100)}cm": score.lead[L][b] for b in FINE_BOXES_M} for L in LEAD_TIMES_S},
    }
