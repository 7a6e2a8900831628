"""Train the networks of ``learned`` (otpviz/prediction/learned_weights.npz) on dev motions 0-249.

    .venv/bin/python docs/fit_learned.py [DATASET] [--out F.npz]

Targets: OTP - hand at every frame of the last TRAIN_WINDOW_S before the transfer of the valid dev
motions 0-249 (250-299 stay held out), as recorded, in NOISY_COPIES copies, each turned about the
vertical through the robot by up to TURN_DEG and with depth tracking's errors simulated, and as the
depth pipeline sees them: rendered from their skeletons (``otpviz synth``, noise seeds RENDER_SEEDS)
and tracked (:func:`tracked_renders`, about 5 minutes a seed on 2 cores); features computed as the
predictor computes them (:class:`ReachFeatures`, frame by frame). Plain numpy: an
ensemble of MEMBERS networks of two tanh layers of HIDDEN, Adam on the mean squared error with an L2
penalty, float64, fixed seeds, so the same data give the same weights. Prints and stores in the
weights file (``provenance``) the 5-fold cross-validated figures of ``learned`` on 0-249 (folds by
motion; each fold's networks and linear prior fitted on the other folds) and its figures on 250-299.

Beside the networks, gradient-boosted trees (TREES trees of depth TREE_DEPTH with vector leaves,
plain numpy: :func:`fit_trees`) are fitted to the same targets; the predictor averages the two.

A second ensemble, the same networks with one output trained for TTT_EPOCHS epochs, estimates the time to the
transfer (s, clipped at TTT_CLIP_S) from the same features at every frame from TTT_BEFORE_S before
the transfer to TTT_AFTER_S after it: ``learned`` ends a walking person's reach when it runs out.

The spread model (:class:`SpreadModel`) is fitted on the cross-validated predictions: each fold's
networks predict the motions they did not see, and the spread is fitted to those errors (from the
first output to the end), so that it is calibrated on motions the model has not trained on.
"""

from __future__ import annotations

import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from fit_extended import fit as fit_linear_prior

from otpviz.evaluation.datasets import Motion, find_motion_files, load_motion
from otpviz.evaluation.metrics import summarize
from otpviz.evaluation.parallel import default_workers, fan_out, render_all
from otpviz.evaluation.recordings import tracked_motion
from otpviz.evaluation.runner import evaluate
from otpviz.geometry import Intrinsics
from otpviz.prediction.extended import ExtendedConfig
from otpviz.sidecars import DataError
from otpviz.prediction.learned import (
    FEATURE_NAMES, LEARNED_WEIGHTS, LearnedConfig, LearnedPredictor, Mlp, ReachFeatures, SpreadModel, Trees,
)
from otpviz.sources.synthetic import plan_renders
from otpviz.types import Phase

TRAIN_WINDOW_S = 1.5
HIDDEN = 16
EPOCHS = 150
BATCH = 256
LEARNING_RATE = 2e-3
L2 = 1e-4
SEED = 0
MEMBERS = 5  # the ensemble's size
NOISY_COPIES = 4
HAND_NOISE_M = 0.015
CHEST_DRIFT_M, CHEST_DRIFT_S, CHEST_NOISE_M = 0.04, 0.5, 0.01
LOST_SHARE = 0.07
TURN_DEG = 15.0  # each copy is turned by up to this much: approaches differ in direction
#: every trained-on motion is also rendered once with each of these noise seeds and tracked (two
#: seeds, 2 and 3, did no better end to end than one); the other seeds are left for the
#: end-to-end check (docs/eval_renders_cv.py)
RENDER_SEEDS = (2,)
RENDER_RESOLUTION, RENDER_FPS = (424, 240), 30  # otpviz synth's defaults
HELD_OUT_FROM = 250  # dev motions with this index or more are never trained on
FOLDS = 5
SPREAD_COVERAGE = 0.9
TTT_BEFORE_S, TTT_AFTER_S, TTT_CLIP_S = 2.5, 0.5, 1.5  # the time-to-transfer network's frames and target
TTT_EPOCHS = 60
TTT_SEED_OFFSET = 50  # its seeds: the OTP network's plus this
SPREAD_MIN_SIGMA_M = 0.005  # a mode no frame of dev reached still gets a region
TREES, TREE_DEPTH, TREE_LEARNING_RATE = 200, 6, 0.1
TREE_MIN_LEAF = 40  # frames: a leaf holds a few motions' worth (a motion gives about 45 frames per copy)
TREE_L2 = 1.0  # a leaf's value: TREE_LEARNING_RATE * (its residuals' sum) / (its frames + TREE_L2)
TREE_BINS = 64  # split candidates per feature: quantiles of the training frames


def motion_index(motion) -> int:
    return int(motion.name.rsplit("_", 1)[1])


def frames(motions, seed: int = SEED, tracked: dict[str, list[Motion]] | None = None):
    """(motion index, copy, motion, t, features, hand) at every frame a predictor would see of
    each motion and of its NOISY_COPIES copies, each turned (:func:`turned`) and with depth
    tracking's errors simulated (:func:`tracking_noise`; copy 0 is the motion as recorded), then
    of its tracked renders in ``tracked`` (by name; :func:`tracked_renders`). ``motion`` is the
    copy's (its reference OTP turned with it; a render's in the render's frame); ``features`` is
    the :class:`ReachFeatures` fed up to that frame."""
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


def tracked_renders(folder: Path, names: set[str], seeds: tuple[int, ...] = RENDER_SEEDS,
                    workers: int | None = None) -> dict[str, list[Motion]]:
    """Each motion of ``folder`` named in ``names`` as the depth pipeline sees it, once per noise
    seed: its skeleton rendered (``otpviz synth --suite dynamic``) into a temporary folder and
    tracked (:func:`otpviz.evaluation.recordings.tracked_motion`). Name -> [one Motion a seed]."""
    intr = Intrinsics.d435_depth(*RENDER_RESOLUTION)
    workers = workers or default_workers()
    out: dict[str, list[Motion]] = {}
    for seed in seeds:
        with tempfile.TemporaryDirectory() as tmp:
            jobs = [j for j in plan_renders(Path(tmp), RENDER_FPS, seed, suite="dynamic", dataset=folder) if j[0].stem in names]
            print(f"rendering {len(jobs)} motions with noise seed {seed}, {workers} workers", flush=True)
            _, failures = render_all(jobs, intr, RENDER_FPS, seed, workers)
            paths = [p for p, _ in jobs]
            if not failures:  # a failed render leaves nothing to track
                tracked, failures = fan_out(tracked_motion, paths, [p.stem for p in paths], workers)
            if failures:
                raise SystemExit(f"{failures[0].name}: {failures[0].message}")
            for m in tracked:
                out.setdefault(m.name, []).append(m)
    return out


def samples(motions, seed: int = SEED, tracked: dict[str, list[Motion]] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(features, OTP - hand) over the training window of each motion and its copies
    (:func:`frames`); then (features, time to the transfer (N, 1)) over the time-to-transfer
    network's frames of the same copies."""
    xs, ys, xt, ts = [], [], [], []
    for _, _, m, t, feats, hand in frames(motions, seed, tracked):
        if m.transfer_time - TTT_BEFORE_S <= t <= m.transfer_time + TTT_AFTER_S:
            x = feats.vector(m.robot_position)
            xt.append(x)
            ts.append([min(m.transfer_time - t, TTT_CLIP_S)])
            if t <= m.transfer_time and t >= m.transfer_time - TRAIN_WINDOW_S:
                xs.append(x)
                ys.append(m.reference_otp - hand)
    return np.array(xs), np.array(ys), np.array(xt), np.array(ts)


def train_all(motions, seed: int, tracked: dict[str, list[Motion]] | None = None) -> tuple[Mlp, Mlp, Trees]:
    """The OTP ensemble, the time-to-transfer ensemble and the OTP trees, trained on ``motions``
    (and the tracked renders of them in ``tracked``)."""
    x, y, xt, ts = samples(motions, tracked=tracked)
    return train(x, y, seed=seed), train(xt, ts, seed=seed + TTT_SEED_OFFSET, epochs=TTT_EPOCHS), fit_trees(x, y)


def fit_trees(x: np.ndarray, y: np.ndarray, n_trees: int = TREES, depth: int = TREE_DEPTH) -> Trees:
    """Gradient boosting of ``y = trees(x)`` on the squared error: each tree is grown level by
    level, every node split where the children's summed squared residuals (over all outputs)
    fall most, on one of TREE_BINS quantile thresholds per feature, with at least TREE_MIN_LEAF
    frames on each side (else the node passes everything left). Deterministic."""
    n, n_features = x.shape
    quantiles = np.linspace(0.0, 1.0, TREE_BINS + 1)[1:-1]
    edges = [np.unique(np.quantile(x[:, f], quantiles)) for f in range(n_features)]
    # bin b of feature f: edges[f][b - 1] < x <= edges[f][b]; a split after bin b is x <= edges[f][b]
    bins = np.column_stack([np.searchsorted(edges[f], x[:, f]) for f in range(n_features)])
    flat = bins + TREE_BINS * np.arange(n_features)
    baseline = y.mean(axis=0)
    residual = y - baseline
    feature = np.zeros((n_trees, 2**depth - 1), np.intp)
    threshold = np.full((n_trees, 2**depth - 1), np.inf)
    leaf = np.zeros((n_trees, 2**depth, y.shape[1]))
    rows = np.arange(n)
    score = lambda r, c: (r**2).sum(axis=-1) / (c + TREE_L2)  # noqa: E731  (the squared error's fall)
    for t in range(n_trees):
        node = np.zeros(n, np.intp)
        for d in range(depth):
            size = 2**d * n_features * TREE_BINS
            cells = (node[:, None] * (n_features * TREE_BINS) + flat).ravel()
            shape = (2**d, n_features, TREE_BINS)
            count = np.bincount(cells, minlength=size).reshape(shape).cumsum(axis=2)
            total = np.stack([np.bincount(cells, np.repeat(residual[:, a], n_features), size) for a in range(y.shape[1])],
                             axis=-1).reshape(*shape, -1).cumsum(axis=2)
            n_all, r_all = count[:, :, -1:], total[:, :, -1:]
            gain = score(total, count) + score(r_all - total, n_all - count) - score(r_all, n_all)
            gain[(count < TREE_MIN_LEAF) | (n_all - count < TREE_MIN_LEAF)] = -np.inf
            gain = gain.reshape(2**d, -1)
            best = gain.argmax(axis=1)
            splits = gain[np.arange(2**d), best] > 1e-12
            f_best, b_best = best // TREE_BINS, best % TREE_BINS
            for p in np.flatnonzero(splits):
                feature[t, 2**d - 1 + p] = f_best[p]
                threshold[t, 2**d - 1 + p] = edges[f_best[p]][b_best[p]]
            node = 2 * node + (splits[node] & (bins[rows, f_best[node]] > b_best[node]))
        in_leaf = np.bincount(node, minlength=2**depth)
        for a in range(y.shape[1]):
            leaf[t, :, a] = TREE_LEARNING_RATE * np.bincount(node, residual[:, a], 2**depth) / (in_leaf + TREE_L2)
        residual -= leaf[t][node]
    return Trees(baseline, feature, threshold, leaf)


def turned(m, angle_rad: float):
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


def tracking_noise(m, rng: np.random.Generator):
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


def train(x: np.ndarray, y: np.ndarray, seed: int = SEED, epochs: int = EPOCHS) -> Mlp:
    """An ensemble of MEMBERS MLPs fitted to ``y = mlp(x)``, member j from seed ``seed + j``
    (its initial weights and batch order)."""
    mean, scale = x.mean(axis=0), x.std(axis=0) + 1e-6
    members = [_train_one((x - mean) / scale, y, np.random.default_rng(seed + j), epochs) for j in range(MEMBERS)]
    layers = tuple((np.stack([m[i] for m in members]), np.stack([m[i + 1] for m in members])) for i in range(0, len(members[0]), 2))
    return Mlp(mean, scale, layers)


def _train_one(xn: np.ndarray, y: np.ndarray, rng: np.random.Generator, epochs: int) -> list[np.ndarray]:
    """[W1, b1, W2, b2, W3, b3] of one MLP, by Adam on the mean squared error."""
    sizes = (xn.shape[1], HIDDEN, HIDDEN, y.shape[1])
    params = []
    for k, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        gain = 0.1 if k == len(sizes) - 2 else 1.0  # a small output layer: start near "the hand is the OTP"
        params += [rng.normal(0.0, gain / np.sqrt(n_in), (n_in, n_out)), np.zeros(n_out)]
    m1 = [np.zeros_like(p) for p in params]
    m2 = [np.zeros_like(p) for p in params]
    step = 0
    for _ in range(epochs):
        order = rng.permutation(len(xn))
        for s in range(0, len(order), BATCH):
            b = order[s : s + BATCH]
            grads = _gradients(params, xn[b], y[b])
            step += 1
            for i, (p, g) in enumerate(zip(params, grads)):
                if i % 2 == 0:
                    g = g + L2 * p
                m1[i] = 0.9 * m1[i] + 0.1 * g
                m2[i] = 0.999 * m2[i] + 0.001 * g * g
                p -= LEARNING_RATE * (m1[i] / (1 - 0.9**step)) / (np.sqrt(m2[i] / (1 - 0.999**step)) + 1e-8)
    return params


def _gradients(params, x, y):
    w1, b1, w2, b2, w3, b3 = params
    a1 = np.tanh(x @ w1 + b1)
    a2 = np.tanh(a1 @ w2 + b2)
    g = 2.0 * (a2 @ w3 + b3 - y) / len(x)
    d2 = (g @ w3.T) * (1 - a2**2)
    d1 = (d2 @ w2.T) * (1 - a1**2)
    return [x.T @ d1, d1.sum(0), a1.T @ d2, d2.sum(0), a2.T @ g, g.sum(0)]


def fit_spread(err: np.ndarray, mode: np.ndarray, ensemble_std: np.ndarray) -> SpreadModel:
    """The spread model of prediction errors ``err`` (N, 3) m at steps of ``mode`` (N,) with the
    walking prior's ``ensemble_std`` (N, 3) m: per axis, sigma = the median of |err| as a linear
    function of the mode and the ensemble std (least absolute deviations, by iteratively
    reweighted least squares), then the factor that puts SPREAD_COVERAGE of the frames inside."""
    onehot = (mode[:, None] == np.arange(3)).astype(float)
    sigma = np.zeros((4, 3))
    for a in range(3):
        x, y = np.column_stack([onehot, ensemble_std[:, a]]), np.abs(err[:, a])
        b = np.linalg.lstsq(x, y, rcond=None)[0]
        for _ in range(100):
            w = 1.0 / np.maximum(np.abs(y - x @ b), 1e-4)
            b = np.linalg.lstsq(x * np.sqrt(w)[:, None], y * np.sqrt(w), rcond=None)[0]
        sigma[:, a] = np.maximum(b, 0.0)
    sigma[:3] = np.maximum(sigma[:3], SPREAD_MIN_SIGMA_M)
    radius = np.sqrt(((err / (sigma[mode] + sigma[3] * ensemble_std)) ** 2).sum(axis=1))
    return SpreadModel(sigma, float(np.quantile(radius, SPREAD_COVERAGE)))


def config(weights: Path, walking_weights: tuple | None = None) -> LearnedConfig:
    """``learned`` with these weights, and with this linear prior (default: ``extended``'s)."""
    cfg = replace(LearnedConfig(), weights_file=str(weights))
    return cfg if walking_weights is None else replace(cfg, walking_weights=walking_weights)


def spread_samples(cfg: LearnedConfig, motions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(error (N, 3) m, mode (N,), ensemble std (N, 3) m) of ``learned`` so configured at every
    step from its first output to its end, pooled over ``motions``."""
    err, mode, std = [], [], []
    for m in motions:
        p = LearnedPredictor(cfg, m.robot_position, m.human_position)
        for k, t in enumerate(m.t):
            s = p.update(float(t), m.hand[k], m.chest[k])
            if s.integrated is None:
                continue
            err.append(s.integrated - m.reference_otp)
            mode.append(p.spread_inputs[0])
            std.append(p.spread_inputs[1])
            if s.phase is Phase.ENDED:
                break
    return np.array(err), np.array(mode), np.array(std)


def save_weights(nets: tuple[Mlp, Mlp, Trees], workdir: Path, spread: SpreadModel | None = None) -> Path:
    path = workdir / f"weights_{len(list(workdir.iterdir()))}.npz"  # a new file each time: weights are cached by file
    nets[0].save(path, {}, spread, nets[1], nets[2])
    return path


def scores(cfg: LearnedConfig, motions) -> list:
    """Each motion's protocol score for ``learned`` so configured."""
    return evaluate(motions, [cfg]).scores[cfg.name]


def headline(motion_scores: list) -> dict:
    """The issue's target lines, in % (convergence: of the movement, median over motions)."""
    f = summarize(motion_scores)
    pct = lambda v: None if v is None else round(100 * v, 1)  # noqa: E731
    return {
        "lead_0.5s_10/15cm": [pct(f["lead"]["0.5"]["in_10cm"]), pct(f["lead"]["0.5"]["in_15cm"])],
        "lead_0.2s_10/15cm": [pct(f["lead"]["0.2"]["in_10cm"]), pct(f["lead"]["0.2"]["in_15cm"])],
        "end_10/15cm": [pct(f["end_10cm"]), pct(f["end_15cm"])],
        "coarse_box_all": pct(f["coarse_box"]["all"]),
        "convergence_15cm_median": pct(f["convergence_15cm_median"]),
        "spread_coverage_90": pct(f["spread_coverage_90"]),
    }


def dev_split(folder: Path) -> tuple[list, list]:
    """(trained-on motions 0-249, held-out motions 250-299): the valid ones with a chest track."""
    motions = [load_motion(p) for p in find_motion_files([folder])]
    motions = [m for m in motions if m.valid and m.chest is not None]
    return [m for m in motions if motion_index(m) < HELD_OUT_FROM], [m for m in motions if motion_index(m) >= HELD_OUT_FROM]


def cross_validation(dev: list, work: Path, tracked: dict[str, list[Motion]] | None = None) -> tuple[list[tuple[LearnedConfig, list]], SpreadModel]:
    """([(fold k's ``learned``, the motions of ``dev`` it did not see)], the spread model fitted on
    their predictions). Fold k's networks and linear prior (``extended``'s, refitted: the
    shipped one saw every fold) were trained on the other folds (and their tracked renders in
    ``tracked``); weights files go to ``work``."""
    folds = np.array_split(np.random.default_rng(SEED).permutation(len(dev)), FOLDS)
    folded = []
    for k, fold in enumerate(folds):
        test = set(fold.tolist())
        train_on = [m for i, m in enumerate(dev) if i not in test]
        nets = train_all(train_on, seed=SEED + 100 * (k + 1), tracked=tracked)
        prior = tuple(map(tuple, fit_linear_prior(train_on, ExtendedConfig())))
        folded.append((nets, prior, config(save_weights(nets, work), prior), [dev[i] for i in sorted(test)]))
    spread = fit_spread(*(np.concatenate(a) for a in zip(*(spread_samples(c, ms) for _, _, c, ms in folded))))
    return [(config(save_weights(nets, work, spread), prior), ms) for nets, prior, _, ms in folded], spread


def fit(folder: Path) -> tuple[tuple[Mlp, Mlp, Trees], SpreadModel, dict]:
    """The shipped models (OTP networks, time-to-transfer networks, OTP trees; trained on all of
    0-249), the spread model and their provenance."""
    dev, held_out = dev_split(folder)
    tracked = tracked_renders(folder, {m.name for m in dev})
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        folds, spread = cross_validation(dev, work, tracked)
        cv_scores = [s for cfg, ms in folds for s in scores(cfg, ms)]
        nets = train_all(dev, seed=SEED, tracked=tracked)
        held = headline(scores(config(save_weights(nets, work, spread)), held_out))
    cv = headline(cv_scores)
    prov = {
        "data": f"{folder.name}: {len(dev)} valid motions with index < {HELD_OUT_FROM} trained on, "
                f"{len(held_out)} from {HELD_OUT_FROM} on held out",
        "split": f"{FOLDS}-fold cross-validation by motion on the trained ones (permutation seed {SEED}; each fold's linear "
                 "prior refitted on its training motions)",
        "seed": SEED,
        "model": f"{MEMBERS} MLPs {len(FEATURE_NAMES)}-{HIDDEN}-{HIDDEN}-3 averaged, tanh; Adam lr {LEARNING_RATE}, L2 {L2}, "
                 f"{EPOCHS} epochs of batches of {BATCH}; targets OTP - hand over the last {TRAIN_WINDOW_S} s; averaged with "
                 f"{TREES} gradient-boosted trees of depth {TREE_DEPTH} on the same (learning rate {TREE_LEARNING_RATE}, "
                 f"at least {TREE_MIN_LEAF} frames a leaf, L2 {TREE_L2}, {TREE_BINS} quantile bins)",
        "time_to_transfer_model": f"the same with 1 output, {TTT_EPOCHS} epochs, seeds + {TTT_SEED_OFFSET}; target the time to "
                                  f"the transfer clipped at {TTT_CLIP_S} s, from {TTT_BEFORE_S} s before it to {TTT_AFTER_S} s after",
        "augmentation": f"{NOISY_COPIES} copies of each motion, each turned about the vertical through the robot by "
                        f"U(-{TURN_DEG:g}, {TURN_DEG:g}) deg: hand noise {HAND_NOISE_M} m, chest drift {CHEST_DRIFT_M} m "
                        f"(correlation {CHEST_DRIFT_S} s) and noise {CHEST_NOISE_M} m, {LOST_SHARE:.0%} of frames dropped; and each motion "
                        f"rendered from its skeleton (otpviz synth {RENDER_RESOLUTION[0]}x{RENDER_RESOLUTION[1]} at {RENDER_FPS} fps, "
                        f"noise seed{'s' * (len(RENDER_SEEDS) > 1)} {', '.join(map(str, RENDER_SEEDS))}) and tracked by the depth pipeline",
        "figures_with": f"learned as configured (mlp_share {LearnedConfig().mlp_share}, end_ttt_s {LearnedConfig().end_ttt_s}, "
                        f"max_prior_speed_mps {LearnedConfig().max_prior_speed_mps})",
        "features": list(FEATURE_NAMES),
        "trained_motions": sorted(m.name for m in dev),  # otpviz eval says when it scores one of these
        "spread": f"sigma per axis (rows walking, standing, ended, ensemble gain) = {np.round(spread.sigma_m, 4).tolist()} m, "
                  f"90 % region = {spread.scale_90:.3f} sigma; fitted on the cross-validated predictions of 0-249",
        "cv_0-249": cv,
        "held_out_250-299": held,
        "numpy": np.__version__,
    }
    return nets, spread, prov


def main(argv: list[str]) -> None:
    args = list(argv)
    out = LEARNED_WEIGHTS
    if "--out" in args:
        i = args.index("--out")
        out = Path(args[i + 1])
        del args[i : i + 2]
    folder = Path(args[0]) if args else Path(__file__).resolve().parents[2] / "shared/datasets/dynamic-handover/dev"
    try:
        (mlp, ttt, trees), spread, prov = fit(folder)
    except DataError as exc:  # a missing folder, no skeletons to render: one line
        raise SystemExit(f"fit_learned: {exc}") from None
    mlp.save(out, prov, spread, ttt, trees)
    print(f"wrote {out}")
    print(f"5-fold CV on 0-{HELD_OUT_FROM - 1}: {prov['cv_0-249']}")
    print(f"held out {HELD_OUT_FROM}-299: {prov['held_out_250-299']}")


if __name__ == "__main__":
    main(sys.argv[1:])
