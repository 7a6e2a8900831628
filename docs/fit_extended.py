"""Refit the walking prior of ``extended`` (``WALKING_WEIGHTS`` in otpviz/prediction/extended.py).

    .venv/bin/python docs/fit_extended.py [../shared/datasets/dynamic-handover/dev]

Least squares of OTP - robot on :func:`walking_features`, over every frame of the last second
before the transfer of the valid dev motions 0-249 (250-299 stay held out), with a ridge of 10 on
all weights but the constant. The features are computed as the predictor computes them (the same
snap-robust chest track). Prints the constant to paste and a 5-fold cross-validated score.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from otpviz.evaluation.datasets import find_motion_files, load_motion
from otpviz.evaluation.metrics import summarize
from otpviz.evaluation.runner import evaluate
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


def fit(motions, cfg: ExtendedConfig) -> np.ndarray:
    xs, ys = [], []
    for m in motions:
        last_second = (m.t >= m.transfer_time - WINDOW_S) & (m.t <= m.transfer_time)
        xs.append(features(m, cfg)[last_second])
        ys.append(np.repeat((m.reference_otp - m.robot_position)[None], last_second.sum(), axis=0))
    x, y = np.vstack(xs), np.vstack(ys)
    ridge = RIDGE * np.diag([0.0] + [1.0] * (x.shape[1] - 1))
    return np.linalg.solve(x.T @ x + ridge, x.T @ y)


def main(folder: Path) -> None:
    motions = [load_motion(f) for f in find_motion_files([folder])]
    dev = [m for m in motions if m.valid and m.chest is not None and int(m.name.rsplit("_", 1)[1]) < 250]
    cfg = ExtendedConfig()
    scores = []
    for fold in range(5):  # cross-validated: fitted without the motions it is scored on
        test = [m for i, m in enumerate(dev) if i % 5 == fold]
        weights = fit([m for i, m in enumerate(dev) if i % 5 != fold], cfg)
        scores += evaluate(test, [replace(cfg, walking_weights=tuple(map(tuple, weights)))]).scores["extended"]
    s = summarize(scores)
    box, lead = s["coarse_box"], s["lead"]
    print(f"5-fold CV on {len(dev)} motions: coarse box x/y/z/all {box['x']:.0%} {box['y']:.0%} {box['z']:.0%} "
          f"{box['all']:.0%}; end 10/15 cm {s['end_10cm']:.0%} {s['end_15cm']:.0%}; convergence into 15 cm "
          f"(median) {s['convergence_15cm_median']:.0%}; lead 0.2 s {lead['0.2']['in_10cm']:.0%} "
          f"{lead['0.2']['in_15cm']:.0%}; lead 0.5 s {lead['0.5']['in_10cm']:.0%} {lead['0.5']['in_15cm']:.0%}")
    weights = fit(dev, cfg)
    print("WALKING_WEIGHTS: tuple = (")
    for row in weights:
        print("    (" + ", ".join(f"{w:.4f}" for w in row) + "),")
    print(")")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/datasets/dynamic-handover/dev"))
