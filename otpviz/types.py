"""Records passed between the stages of otpviz.

Frames: the **robot frame** has z up, y horizontal from the robot towards the human, x = y × z
(the paper's evaluation frame). Units: meters and seconds throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np


class Phase(str, Enum):
    """Where a predictor is in one reach."""

    IDLE = "idle"  # no handover intent detected yet: no OTP
    FIXATION = "fixation"  # intent detected; output is the static OTP alone (Feature 1)
    BLENDING = "blending"  # output is W * dynamic + (1 - W) * static
    ENDED = "ended"  # t_f reached or hand moving away; the last output stays in force


class Event(str, Enum):
    """Things a predictor reports once per reach, at the step where they happen."""

    INTENT = "intent"  # handover intent detected, t_0 set
    DYNAMIC_USABLE = "t_s"  # dynamic OTP entered the interaction space (or t_0 without Feature 1)
    PEAK = "peak"  # speed peak detected (Feature 3 updates t_f here)
    END_TIME = "end:t_f"  # t_c reached t_f
    END_AWAY = "end:away"  # the hand moves away from the robot


@dataclass(frozen=True)
class PredictionStep:
    """The predictor's output for one hand observation (robot frame, m; times in s).

    ``integrated`` is what a robot would be sent; it is None while ``phase`` is IDLE and frozen
    at its last value once ENDED. ``dynamic`` is None where the model is undefined (s <= 0).
    """

    t: float
    phase: Phase
    static: np.ndarray | None = None
    dynamic: np.ndarray | None = None
    integrated: np.ndarray | None = None
    weight: float = 0.0
    t0: float | None = None
    ts: float | None = None
    tf: float | None = None
    speed_mps: float = 0.0
    events: tuple[Event, ...] = field(default_factory=tuple)
