"""Records passed between the stages of otpviz.

Frames: the **robot frame** has z up, y horizontal from the robot towards the human, x = y × z
(the paper's evaluation frame). Units: meters and seconds throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from otpviz.geometry import Intrinsics

#: which hand hands over (the depth initializer looks for it): a sidecar's ``hand``, ``--hand``
HANDS = ("right", "left", "any")


class Phase(str, Enum):
    """Where a predictor is in one reach."""

    IDLE = "idle"  # no handover intent detected yet: no OTP
    FIXATION = "fixation"  # intent detected; output is the static OTP alone (Feature 1)
    BLENDING = "blending"  # output is W * dynamic + (1 - W) * static
    ENDED = "ended"  # t_f reached or hand moving away; the last output stays in force


class Event(str, Enum):
    """Things a predictor reports at the step where they happen (the reach's once per reach)."""

    INTENT = "intent"  # handover intent detected, t_0 set
    DYNAMIC_USABLE = "t_s"  # dynamic OTP entered the interaction space (or t_0 without Feature 1)
    PEAK = "peak"  # speed peak detected (Feature 3 updates t_f here)
    END_TIME = "end:t_f"  # t_c reached t_f
    END_AWAY = "end:away"  # the hand moves away from the robot
    ABANDONED = "abandoned"  # a reach came to its end far from the robot: not the transfer, back to waiting for one
    WITHDRAWN = "withdrawn"  # the person went back out of the start distance: no prediction until they come again
    HESITATED = "hesitated"  # the approach stalled or stepped back (or never began): learned's hesitant models
    HESITATION_OVER = "hesitation over"  # no stall or step back for a while: learned's walk-by models again


@dataclass(frozen=True)
class PredictionStep:
    """The predictor's output for one hand observation (robot frame, m; times in s).

    ``integrated`` is what a robot would be sent; it is None while ``phase`` is IDLE and frozen
    at its last value once ENDED. ``dynamic`` is None where the model is undefined (s <= 0).
    ``spread``, from predictors that give one, is the predicted 90 % region around
    ``integrated``: the half-axes (m, robot x, y, z) of an axis-aligned ellipsoid.
    ``time_to_transfer_s``, from predictors that estimate it, is how long they expect the reach
    still to take (s; at or below their threshold the reach ends).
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
    spread: np.ndarray | None = None
    time_to_transfer_s: float | None = None


@dataclass
class Frame:
    """One depth frame (and optional color) from a source.

    ``depth`` is (H, W): uint16 in units of ``depth_scale`` meters (0 = no data), or float in
    meters (NaN, inf or 0 = no data). ``timestamp_s`` is the device clock, ``arrival_s`` the
    host's ``time.perf_counter()`` when the frame reached otpviz.
    """

    depth: np.ndarray
    depth_scale: float
    intrinsics: "Intrinsics"
    timestamp_s: float
    frame_number: int
    arrival_s: float
    color: np.ndarray | None = None  # (H, W, 3) uint8 RGB
    color_intrinsics: "Intrinsics | None" = None
    depth_to_color: np.ndarray | None = None  # 4x4, camera frame of depth to that of color
    #: frames the camera sent since the previous one that never reached otpviz (live sources)
    lost_before: int = 0


class TrackStatus(str, Enum):
    TRACKING = "tracking"
    INITIALIZED = "initialized"  # first observation after a (re-)initialization
    #: the hand is not wholly in sight (it runs into the image's edge): the track goes on with what
    #: is in view, but its position is not vouched for as the hand's, and predictors are not fed it
    HIDDEN = "hidden"
    LOST = "lost"  # no plausible hand in this frame; the tracker re-initializes


@dataclass
class HandObservation:
    """The tracker's result for one depth frame. Points in the **camera frame** (m) unless the
    name says robot; ``position_robot``/``velocity_robot`` are set when a camera mount is known.
    Every intermediate of the tracking step is kept so a viewer can show why it went wrong."""

    t: float  # device timestamp, s
    frame_number: int
    status: TrackStatus
    position: np.ndarray | None = None  # x_hand, camera frame
    velocity: np.ndarray | None = None  # m/s, camera frame
    seed: np.ndarray | None = None
    approx: np.ndarray | None = None  # x_approx
    region: np.ndarray | None = None  # (K, 3) hand region points
    boundary: np.ndarray | None = None  # (M, 3) boundary points of the region
    behind: np.ndarray | None = None  # (B, 3) region points next to a nearer surface: the hand may have gone behind it
    position_robot: np.ndarray | None = None
    velocity_robot: np.ndarray | None = None
    body_robot: np.ndarray | None = None  # the person's chest estimate, robot frame
    body: object = field(default=None, repr=False)  # the body tracker's BodyEstimate on this frame
    processing_ms: float = 0.0  # tracking work on this frame
    delay_ms: float = 0.0  # frame arrival -> observation ready (queueing included)
    queue_ms: float = 0.0  # of which waiting in the catch-up buffer
    events: tuple[str, ...] = ()
    reason: str = ""  # why a frame was LOST or HIDDEN
    frame: Frame | None = field(default=None, repr=False)  # the frame this observation is of

    @property
    def seen(self) -> bool:
        """The position is the hand's, as far as the tracker can tell (what predictors are fed)."""
        return self.status in (TrackStatus.TRACKING, TrackStatus.INITIALIZED)
