"""Would a causal estimate of the time to transfer help ``learned``? (docs/learned.md, "Timing")

    .venv/bin/python docs/probe_time_to_transfer.py [DATASET]     # about 4 minutes

On dev 0-249, 5-fold cross-validated by motion, with fit_learned's data (the last 1.5 s, noisy
copies) and networks (EPOCHS shortened to 60), the OTP network alone is scored at the frame in
force 0.5 s and 0.2 s before each transfer (% inside 10 / 15 cm on every axis) with four inputs:
its 26 features; plus a causal time-to-transfer estimate (a network on the same features, fitted
on the training folds); plus the true time to transfer (not causal); plus the true time blurred
by 0.25 s of noise.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import fit_learned as fl
from otpviz.evaluation.datasets import find_motion_files, load_motion
from otpviz.prediction.learned import Mlp

EPOCHS = 60
LEADS_S = (0.5, 0.2)
BLUR_S = 0.25


def samples(motions, seed: int = fl.SEED):
    """fit_learned's OTP rows, with the time to transfer (s) and (motion, copy) of each row."""
    x, y, ttt, ids = [], [], [], []
    for j, copy, m, t, feats, hand in fl.frames(motions, seed):
        if m.transfer_time - fl.TRAIN_WINDOW_S <= t <= m.transfer_time:
            x.append(feats.vector(m.robot_position))
            y.append(m.reference_otp - hand)
            ttt.append(m.transfer_time - t)
            ids.append((j, copy))
    return np.array(x), np.array(y), np.array(ttt), np.array(ids)


def predict(mlp: Mlp, x: np.ndarray) -> np.ndarray:
    """(N, n_out): the ensemble's mean on every row of ``x``."""
    a = np.broadcast_to((x - mlp.mean) / mlp.scale, (mlp.layers[0][0].shape[0], *x.shape))
    for w, b in mlp.layers[:-1]:
        a = np.tanh(np.einsum("kni,kio->kno", a, w) + b[:, None])
    w, b = mlp.layers[-1]
    return (np.einsum("kni,kio->kno", a, w) + b[:, None]).mean(axis=0)


def lead_hits(pred: np.ndarray, y: np.ndarray, ttt: np.ndarray, ids: np.ndarray) -> str:
    """% of motions (as recorded, copy 0) inside 10 / 15 cm at each of LEADS_S before the transfer."""
    out = []
    for lead in LEADS_S:
        hits = []
        for j in np.unique(ids[:, 0]):
            rows = np.flatnonzero((ids[:, 0] == j) & (ids[:, 1] == 0))
            k = rows[np.argmin(np.where(ttt[rows] >= lead - 1e-6, ttt[rows], np.inf))]
            e = np.abs(pred[k] - y[k])
            hits.append(((e <= 0.10).all(), (e <= 0.15).all()))
        h = 100 * np.mean(hits, axis=0)
        out.append(f"{lead} s: {h[0]:.0f} / {h[1]:.0f}")
    return ", ".join(out)


def main(argv: list[str]) -> None:
    folder = Path(argv[0]) if argv else Path(__file__).resolve().parents[2] / "shared/datasets/dynamic-handover/dev"
    motions = [load_motion(p) for p in find_motion_files([folder])]
    dev = [m for m in motions if m.valid and m.chest is not None and fl.motion_index(m) < fl.HELD_OUT_FROM]
    x, y, ttt, ids = samples(dev)
    folds = np.array_split(np.random.default_rng(fl.SEED).permutation(len(dev)), fl.FOLDS)
    for variant in ("features", "+ estimated time to transfer", "+ true time to transfer", f"+ true time, blurred {BLUR_S} s"):
        pred, ttt_err = np.zeros_like(y), []
        for k, fold in enumerate(folds):
            test = np.isin(ids[:, 0], fold)
            extra = []
            if variant.startswith("+ estimated"):
                estimate = predict(fl.train(x[~test], ttt[~test, None], seed=50 + k, epochs=EPOCHS), x)[:, 0]
                ttt_err.append(np.abs(estimate[test] - ttt[test]))
                extra = [estimate]
            elif variant.startswith("+ true time,"):
                extra = [ttt + np.random.default_rng(k).normal(0.0, BLUR_S, len(ttt))]
            elif variant.startswith("+ true"):
                extra = [ttt]
            xv = np.column_stack([x, *extra])
            pred[test] = predict(fl.train(xv[~test], y[~test], seed=k, epochs=EPOCHS), xv[test])
        line = f"{variant:32s} {lead_hits(pred, y, ttt, ids)}"
        if ttt_err:
            e = np.concatenate(ttt_err)
            line += (f"   (its error: mean {np.mean(e):.3f} s, median {np.median(e):.3f} s; "
                     f"a constant's: {np.mean(np.abs(ttt - np.median(ttt))):.3f} s)")
        print(line, flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
