"""Would a longer history of the hand help ``learned``? (docs/learned.md, "What limits it")

    .venv/bin/python docs/probe_history_features.py [--full] [--seed-offset N]   # 5 min a variant; --full 10

``ReachFeatures`` look back 0.5 s at most (1.0 s for the chest's velocity). This probe adds, one
group at a time, what a reach's longer course might tell of its end, all causal and all from the
hand and chest a predictor gets:
- ``peak``: the hand's peak speed over the last 1.5 s, the time since that peak (s), and the speed now
  as a share of it (a minimum-jerk reach peaks half-way);
- ``lag1``: the change of hand - chest over 1.0 s;
- ``dist``: the hand's horizontal distance to the robot now, its least over 1.5 s, and how much it
  fell over 1.5 s.
On dev 0-249, 5-fold cross-validated by motion, with fit_learned's rows (the motions as recorded
and their noisy, turned copies): the OTP network alone (60 epochs, as probe_time_to_transfer.py) at
the frame in force 0.5 s and 0.2 s before each transfer, and the time-to-transfer network on the same
inputs: % of motions whose hand is inside 10 / 15 cm of the OTP where its estimate first reaches 0 s.
``--full`` trains the OTP network as shipped (150 epochs) and adds ``fit_trees`` and the two's mean.
"""

from __future__ import annotations

import argparse
from collections import deque
from pathlib import Path

import numpy as np

import fit_learned as fl
import probe_time_to_transfer as pt
from otpviz.evaluation.datasets import find_motion_files, load_motion
from otpviz.kinematics import least_squares_velocity
from otpviz.prediction.learned import point_at

HISTORY_S = 1.5
GROUPS = ("peak", "lag1", "dist")


class History:
    """The hand's (and chest's) samples over the last HISTORY_S, and the hand's speed at each."""

    def __init__(self) -> None:
        self.hand: deque = deque()
        self.chest: deque = deque()
        self.speed: deque = deque()  # (t, m/s over the last 0.1 s)

    def add(self, t: float, hand: np.ndarray, chest: np.ndarray) -> None:
        for track, point in ((self.hand, hand), (self.chest, chest)):
            track.append((t, *point.tolist()))
            while track[0][0] < t - HISTORY_S:
                track.popleft()
        recent = [s for s in self.hand if s[0] >= t - 0.1 - 1e-9]
        v = least_squares_velocity(recent) if len(recent) >= 2 else np.zeros(3)
        self.speed.append((t, float(np.linalg.norm(v))))
        while self.speed[0][0] < t - HISTORY_S:
            self.speed.popleft()

    def groups(self, t: float, robot: np.ndarray) -> dict[str, list[float]]:
        speed = np.array(self.speed)
        k = int(np.argmax(speed[:, 1]))
        hand = np.array(self.hand)[:, 1:]
        to_robot = np.linalg.norm(hand[:, :2] - robot[:2], axis=1)
        rel_now = hand[-1] - np.array(self.chest[-1][1:])
        rel_then = np.subtract(point_at(self.hand, t - 1.0), point_at(self.chest, t - 1.0))
        return {"peak": [speed[k, 1], t - speed[k, 0], speed[-1, 1] / max(speed[k, 1], 0.1)],
                "lag1": list(rel_now - rel_then),
                "dist": [to_robot[-1], to_robot.min(), to_robot[0] - to_robot[-1]]}


def samples(motions):
    """fit_learned's time-to-transfer rows (2.5 s before the transfer to 0.5 s after), with each
    group's columns, OTP - hand, the time to the transfer (s) and (motion, copy)."""
    x, extra, y, ttt, ids = [], {g: [] for g in GROUPS}, [], [], []
    current = None
    for j, copy, m, t, feats, hand in fl.frames(motions):
        if current != (j, copy):
            current, history = (j, copy), History()
        history.add(t, hand, feats.chest.last)
        if m.transfer_time - fl.TTT_BEFORE_S <= t <= m.transfer_time + fl.TTT_AFTER_S:
            x.append(feats.vector(m.robot_position))
            for g, v in history.groups(t, m.robot_position).items():
                extra[g].append(v)
            y.append(m.reference_otp - hand)
            ttt.append(m.transfer_time - t)
            ids.append((j, copy))
    return np.array(x), {g: np.array(v) for g, v in extra.items()}, np.array(y), np.array(ttt), np.array(ids)


def end_hits(estimate: np.ndarray, y: np.ndarray, ttt: np.ndarray, ids: np.ndarray) -> str:
    """% of motions (as recorded) whose hand is inside 10 / 15 cm of the OTP at the first frame of
    the last 1.5 s where the estimate is 0 s or less (the last frame if none is)."""
    hits = []
    for j in np.unique(ids[:, 0]):
        rows = np.flatnonzero((ids[:, 0] == j) & (ids[:, 1] == 0) & (ttt <= fl.TRAIN_WINDOW_S))
        fired = rows[estimate[rows] <= 0.0]
        e = np.abs(y[fired[0] if len(fired) else rows[-1]])
        hits.append(((e <= 0.10).all(), (e <= 0.15).all()))
    h = 100 * np.mean(hits, axis=0)
    return f"end {h[0]:.1f} / {h[1]:.1f}"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("dataset", nargs="?", type=Path,
                        default=Path(__file__).resolve().parents[2] / "shared/datasets/dynamic-handover/dev")
    parser.add_argument("--full", action="store_true", help="the OTP network as shipped, the trees and their mean")
    parser.add_argument("--seed-offset", type=int, default=0, help="added to the networks' seeds")
    args = parser.parse_args()
    motions = [load_motion(p) for p in find_motion_files([args.dataset])]
    dev = [m for m in motions if m.valid and m.chest is not None and fl.motion_index(m) < fl.HELD_OUT_FROM]
    x, extra, y, ttt, ids = samples(dev)
    window = (ttt >= 0) & (ttt <= fl.TRAIN_WINDOW_S)  # the OTP models' rows
    folds = np.array_split(np.random.default_rng(fl.SEED).permutation(len(dev)), fl.FOLDS)
    for variant in ("", *GROUPS, "+".join(GROUPS)):
        xv = np.column_stack([x, *(extra[g] for g in variant.split("+") if g)])
        otp, trees, estimate = np.zeros_like(y), np.zeros_like(y), np.zeros(len(ttt))
        for k, fold in enumerate(folds):
            test = np.isin(ids[:, 0], fold)
            train = ~test & window
            epochs = fl.EPOCHS if args.full else pt.EPOCHS
            otp[test] = pt.predict(fl.train(xv[train], y[train], seed=args.seed_offset + k, epochs=epochs), xv[test])
            estimate[test] = pt.predict(fl.train(xv[~test], np.minimum(ttt[~test], fl.TTT_CLIP_S)[:, None],
                                                 seed=args.seed_offset + fl.TTT_SEED_OFFSET + k, epochs=fl.TTT_EPOCHS),
                                        xv[test])[:, 0]
            if args.full:
                fitted = fl.fit_trees(xv[train], y[train])
                trees[test] = np.array([fitted(row) for row in xv[test]])
        name = variant or "the 26 features"
        w = window
        print(f"{name:18s} network {pt.lead_hits(otp[w], y[w], ttt[w], ids[w])}, {end_hits(estimate, y, ttt, ids)}", flush=True)
        if args.full:
            print(f"{'':18s} trees   {pt.lead_hits(trees[w], y[w], ttt[w], ids[w])}", flush=True)
            print(f"{'':18s} mean    {pt.lead_hits(0.5 * (otp[w] + trees[w]), y[w], ttt[w], ids[w])}", flush=True)


if __name__ == "__main__":
    main()
