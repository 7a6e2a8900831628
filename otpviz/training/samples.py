"""Training rows for ``learned``: every frame a predictor would see of each motion, of its noisy,
turned copies and of its tracked renders, with the features computed as the predictor computes
them (:class:`ReachFeatures`, frame by frame). Robot frame, meters and seconds."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from otpviz.evaluation.datasets import Motion
from otpviz.prediction.learned import ReachFeatures

TRAIN_WINDOW_S = 1.5  # the OTP models' targets: OTP - hand over this long before the transfer
NOISY_COPIES = 4
HAND_NOISE_M = 0.015
CHEST_DRIFT_M, CHEST_DRIFT_S, CHEST_NOISE_M = 0.04, 0.5, 0.01
LOST_SHARE = 0.07
TURN_DEG = 15.0  # each copy is turned by up to this much: approaches differ in direction
TTT_BEFORE_S, TTT_AFTER_S, TTT_CLIP_S = 2.5, 0.5, 1.5  # the time-to-transfer network's frames and target


def frames(motions, seed: int, tracked: dict[str, list[Motion]] | None = None):
    """(motion index, copy, motion, t, features, hand) at every frame a predictor would see of
    each motion and of its NOISY_COPIES copies, each turned (:func:`turned`) and with depth
    tracking's errors simulated (:func:`tracking_noise`; copy 0 is the motion as recorded), then
    of its tracked renders in ``tracked`` (by name). ``motion`` is the copy's (its reference OTP
    turned with it; a render's in the render's frame); ``features`` is the :class:`ReachFeatures`
    fed up to that frame."""
    rng = np.random.default_rng(seed)
    for j, recorded in enumerate(motions):
        for copy in range(1 + NOISY_COPIES):
            m = recorded if copy == 0 else turned(recorded, np.deg2rad(rng.uniform(-TURN_DEG, TURN_DEG)))
            hand, chest, keep = (m.hand, m.chest, np.ones(len(m.t), bool)) if copy == 0 else tracking_noise(m, rng)
            feats = ReachFeatures()
            for k in np.flatnonzero(keep):
                t = float(m.t[k])
                feats.add(t, hand[k], chest[k])
                yield j, copy, m, t, feats, hand[k]
        for copy, m in enumerate((tracked or {}).get(recorded.name, ()), start=1 + NOISY_COPIES):
            feats, seen = ReachFeatures(), False
            for k, t in enumerate(m.t):
                chest = m.chest[k] if np.isfinite(m.chest[k]).all() else None
                seen = seen or chest is not None
                # as the predictor: the last chest while the body is lost, the initial position before one
                feats.add(float(t), m.hand[k], chest if chest is not None or seen else m.human_position)
                yield j, copy, m, float(t), feats, m.hand[k]


def samples(motions, seed: int, tracked: dict[str, list[Motion]] | None = None) -> tuple[np.ndarray, ...]:
    """(features, OTP - hand (N, 3) m) over the training window of each motion and its copies
    (:func:`frames`); then (features, time to the transfer (N, 1) s) over the time-to-transfer
    network's frames of the same copies; then the index in ``motions`` of each row of the two."""
    xs, ys, xt, ts, jx, jt = [], [], [], [], [], []
    for j, _, m, t, feats, hand in frames(motions, seed, tracked):
        if m.transfer_time - TTT_BEFORE_S <= t <= m.transfer_time + TTT_AFTER_S:
            x = feats.vector(m.robot_position)
            xt.append(x)
            ts.append([min(m.transfer_time - t, TTT_CLIP_S)])
            jt.append(j)
            if t <= m.transfer_time and t >= m.transfer_time - TRAIN_WINDOW_S:
                xs.append(x)
                ys.append(m.reference_otp - hand)
                jx.append(j)
    return np.array(xs), np.array(ys), np.array(xt), np.array(ts), np.array(jx, int), np.array(jt, int)


def turned(m: Motion, angle_rad: float) -> Motion:
    """Motion ``m`` with everything the human does (hand, chest, start, reference OTP) turned by
    ``angle_rad`` about the vertical through the robot: the same handover approached from
    another direction. The features are robot-relative, so this is new data for them, while
    the dataset's approaches all start along +y."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    robot = np.asarray(m.robot_position, float)
    turn = lambda p: (np.asarray(p, float) - robot) @ rotation.T + robot  # noqa: E731
    return replace(m, hand=turn(m.hand), chest=turn(m.chest), human_position=turn(m.human_position),
                   reference_otp=turn(m.reference_otp))


def tracking_noise(m: Motion, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(hand, chest, frames kept) of motion ``m`` as the depth pipeline sees it, roughly: white
    noise on the hand, a slowly wandering offset plus white noise on the chest, frames lost."""
    n = len(m.t)
    hand = m.hand + rng.normal(0.0, HAND_NOISE_M, (n, 3))
    dt = float(np.median(np.diff(m.t))) if n > 1 else 1 / 30
    a = np.exp(-dt / CHEST_DRIFT_S)
    drift = np.zeros((n, 3))
    drift[0] = rng.normal(0.0, CHEST_DRIFT_M, 3)
    for k in range(1, n):
        drift[k] = a * drift[k - 1] + np.sqrt(1 - a * a) * rng.normal(0.0, CHEST_DRIFT_M, 3)
    chest = m.chest + drift + rng.normal(0.0, CHEST_NOISE_M, (n, 3))
    return hand, chest, rng.random(n) >= LOST_SHARE
