"""The models' fits, plain numpy, float64, fixed seeds (the same data and seed give the same
weights on one machine; across machines BLAS kernels change the last bits, see
tests/test_training.py): an ensemble of MLPs by Adam, gradient-boosted trees with vector leaves,
and the spread model of the prediction errors."""

from __future__ import annotations

import numpy as np

from otpviz.prediction.learned import Mlp, SpreadModel, Trees

HIDDEN = 16
BATCH = 256
LEARNING_RATE = 2e-3
L2 = 1e-4
MEMBERS = 5  # the ensemble's size
TREES, TREE_DEPTH, TREE_LEARNING_RATE = 200, 6, 0.1
TREE_MIN_LEAF = 40  # frames: a leaf holds a few motions' worth (a motion gives about 45 frames per copy)
TREE_L2 = 1.0  # a leaf's value: TREE_LEARNING_RATE * (its residuals' sum) / (its frames + TREE_L2)
TREE_BINS = 64  # split candidates per feature: quantiles of the training frames
SPREAD_COVERAGE = 0.9
SPREAD_MIN_SIGMA_M = 0.005  # a mode no training frame reached still gets a region


def train(x: np.ndarray, y: np.ndarray, seed: int, epochs: int) -> Mlp:
    """An ensemble of MEMBERS MLPs fitted to ``y = mlp(x)``, member j from seed ``seed + j``
    (its initial weights and batch order)."""
    mean, scale = x.mean(axis=0), x.std(axis=0) + 1e-6
    members = [_train_one((x - mean) / scale, y, np.random.default_rng(seed + j), epochs) for j in range(MEMBERS)]
    layers = tuple((np.stack([m[i] for m in members]), np.stack([m[i + 1] for m in members])) for i in range(0, len(members[0]), 2))
    return Mlp(mean, scale, layers)


def _train_one(xn: np.ndarray, y: np.ndarray, rng: np.random.Generator, epochs: int) -> list[np.ndarray]:
    """[W1, b1, W2, b2, W3, b3] of one MLP with two tanh layers of HIDDEN, by Adam on the mean
    squared error with an L2 penalty on the weights."""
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
