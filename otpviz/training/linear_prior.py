"""``extended``'s walking prior (``WALKING_WEIGHTS`` in otpviz/prediction/extended.py): least
squares of OTP - robot on :func:`walking_features` over every frame of the last WINDOW_S before
the transfer, with a ridge of RIDGE on all weights but the constant. The features are computed as
the predictor computes them (the same snap-robust chest track). Robot frame, meters."""

from __future__ import annotations

import numpy as np

from otpviz.prediction.extended import ExtendedConfig, _Track, walking_features

WINDOW_S = 1.0
RIDGE = 10.0


def features(motion, cfg: ExtendedConfig) -> np.ndarray:
    body = _Track(cfg.body_window_s, cfg.max_hand_speed_mps, cfg.max_rejected)
    rows = []
    for k, t in enumerate(motion.t):
        body.add(float(t), motion.chest[k])
        v = body.velocity()
        v[2] = 0.0
        rows.append(walking_features(motion.robot_position, body.last, v, motion.hand[k]))
    return np.array(rows)


def fit_linear_prior(motions, cfg: ExtendedConfig) -> np.ndarray:
    """The prior's weights (features x 3) fitted on ``motions`` (each with a chest track)."""
    xs, ys = [], []
    for m in motions:
        last = (m.t >= m.transfer_time - WINDOW_S) & (m.t <= m.transfer_time)
        xs.append(features(m, cfg)[last])
        ys.append(np.repeat((m.reference_otp - m.robot_position)[None], last.sum(), axis=0))
    x, y = np.vstack(xs), np.vstack(ys)
    ridge = RIDGE * np.diag([0.0] + [1.0] * (x.shape[1] - 1))
    return np.linalg.solve(x.T @ x + ridge, x.T @ y)
