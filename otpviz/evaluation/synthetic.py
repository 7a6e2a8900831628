"""Parametric handover motions in the paper's setting: the human stands in front of the robot,
then reaches with a minimum-jerk-like, slightly asymmetric movement of 1.24 +- 0.28 s.

Hand and chest trajectories in the robot frame (m, s), with the reference OTP at the reach's end:
ground truth for the predictor, in the dataset's file format (see ``datasets.save_motion``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from otpviz.evaluation.datasets import Motion
from otpviz.prediction.minjerk import minjerk_progress

ROBOT_CHEST_M = np.array([0.0, 0.0, 1.10])  # a chest-mounted camera about 1.1 m up


@dataclass(frozen=True)
class StaticHandoverParams:
    """One static handover. Positions robot frame (m), times s."""

    chest_m: tuple[float, float, float] = (0.0, 1.15, 1.30)  # the standing human's chest
    hand_rest_offset_m: tuple[float, float, float] = (0.20, -0.05, -0.35)  # hand beside the hip
    otp_m: tuple[float, float, float] = (0.10, 0.60, 1.05)
    wait_s: float = 0.8  # standing still before the reach
    duration_s: float = 1.24  # reach duration
    skew: float = 1.0  # time warp exponent: <1 peaks early, >1 late
    hold_s: float = 0.6  # hand held at the OTP after the transfer
    noise_m: float = 0.003  # tracking noise (std per axis)
    sway_m: float = 0.01  # body sway amplitude
    fps: float = 30.0


def reach_profile(s: np.ndarray, skew: float) -> np.ndarray:
    """Progress in [0, 1] of a minimum-jerk reach under the time warp ``s**skew``."""
    return minjerk_progress(np.clip(s, 0.0, 1.0) ** skew)


def static_handover(name: str, p: StaticHandoverParams, seed: int = 0) -> Motion:
    """Sample the trajectories of one static handover (deterministic given ``seed``)."""
    rng = np.random.default_rng(seed)
    total = p.wait_s + p.duration_s + p.hold_s
    t = np.arange(0.0, total + 1e-9, 1.0 / p.fps)
    chest0 = np.asarray(p.chest_m, dtype=float)
    sway = p.sway_m * np.sin(2 * np.pi * 0.3 * t + rng.uniform(0, 2 * np.pi))
    chest = chest0 + np.outer(sway, [1.0, 0.3, 0.0])
    start = chest0 + np.asarray(p.hand_rest_offset_m, dtype=float)
    otp = np.asarray(p.otp_m, dtype=float)
    s = (t - p.wait_s) / p.duration_s
    hand = start + np.outer(reach_profile(s, p.skew), otp - start)
    hand = hand + np.outer(sway, [1.0, 0.3, 0.0]) * (s < 0)[:, None]
    hand = hand + rng.normal(0.0, p.noise_m, hand.shape)
    transfer = p.wait_s + p.duration_s
    return Motion(
        name=name,
        t=np.round(t, 4),
        hand=hand,
        chest=chest,
        robot_position=ROBOT_CHEST_M.copy(),
        human_position=chest0.copy(),
        reference_otp=otp,
        transfer_time=round(transfer, 4),
        valid=True,
        meta={
            "source": "otpviz synthetic static handover",
            "seed": seed,
            "fps": p.fps,
            "reach_onset_time": round(p.wait_s, 4),
            "reach_duration": round(p.duration_s, 4),
            "skew": round(p.skew, 4),
        },
    )


def random_static_params(rng: np.random.Generator) -> StaticHandoverParams:
    """Draw a handover from the paper's variation: 1.7-1.9 m people standing 0.9-1.4 m away,
    offset left/right, hands close to or far from the body, 1.24 +- 0.28 s reaches."""
    height = rng.uniform(1.65, 1.95)
    chest = (rng.uniform(-0.3, 0.3), rng.uniform(0.9, 1.4), 0.75 * height)
    reach_frac = rng.uniform(0.45, 0.6)  # the OTP lies a bit past half-way from the human
    otp = (
        chest[0] * 0.5 + rng.uniform(-0.1, 0.1) + 0.12,
        chest[1] * (1 - reach_frac),
        chest[2] - rng.uniform(0.15, 0.35),
    )
    return StaticHandoverParams(
        chest_m=chest,
        hand_rest_offset_m=(rng.uniform(0.15, 0.3), rng.uniform(-0.1, 0.05), -rng.uniform(0.25, 0.45)),
        otp_m=otp,
        wait_s=rng.uniform(0.5, 1.2),
        duration_s=float(np.clip(rng.normal(1.24, 0.28), 0.7, 2.0)),
        skew=rng.uniform(0.85, 1.2),
        hold_s=rng.uniform(0.4, 0.8),
    )


def static_handover_set(count: int, seed: int = 0) -> list[Motion]:
    """``count`` varied static handovers, deterministic given ``seed``."""
    if not 1 <= count <= 10000:
        raise ValueError(f"count must be in 1..10000, got {count}")
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        params = random_static_params(rng)
        out.append(static_handover(f"static_{k}", params, seed=seed * 100003 + k))
    return out
