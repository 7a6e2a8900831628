"""``learned``: ``extended`` whose prior and walking end are learnt on dev motions.

What the models see is only what the depth pipeline gives a predictor: the hand and the chest,
with their recent history (:class:`ReachFeatures`). A small MLP ensemble and gradient-boosted
trees (:class:`Trees`) each predict OTP - hand; the walking prior is the mean of their mean and
``extended``'s linear prior (``mlp_share``), for a walker and for a standing person before a
reach (a hesitant person's pause or step back). Weights fitted with hesitant motions carry a
second set of these models and prior, trained on walk-by and hesitant motions alike, used once
the approach has hesitated (:class:`Hesitation`). A walking person's reach ends when
a second MLP on the same features says the transfer is due (its time-to-transfer estimate reaches
``end_ttt_s``). Everything else (walking or standing, the standing person's minimum-jerk reach) is
``extended``'s. Each step also gives its 90 % region (:class:`SpreadModel`), calibrated on dev by
cross-validation.

Inference is numpy only; the weights are package data in ``.npz`` (no pickle), written with their
provenance by ``otpviz fit`` (otpviz/training). Robot frame, meters and seconds throughout.
"""

from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import dataclass, replace
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np

from otpviz.kinematics import least_squares_velocity, limit_speed
from otpviz.prediction.extended import ExtendedConfig, ExtendedPredictor, _Track, linear_prior
from otpviz.types import Event, Phase, PredictionStep

#: the shipped weights (otpviz fit writes them)
LEARNED_WEIGHTS = Path(__file__).with_name("learned_weights.npz")
#: the hand - chest offset is also taken relative to where it was this long ago (s)
FEATURE_LAGS_S = (0.1, 0.2, 0.3, 0.5)
HAND_VELOCITY_S = 0.1  # the hand's velocity: least-squares slope over this span
CHEST_VELOCITY_S = 1.0  # the chest's: over about a step cycle (steps sway the chest)
#: the features' layout, in order (names of the columns of ReachFeatures.vector)
FEATURE_NAMES = (
    "hand-robot x", "hand-robot y", "hand-robot z", "chest-robot x", "chest-robot y", "chest-robot z",
    "chest vx", "chest vy", "hand-chest x", "hand-chest y", "hand-chest z",
    *(f"hand-chest change over {lag:.1f} s {a}" for lag in FEATURE_LAGS_S for a in "xyz"),
    "hand vx", "hand vy", "hand vz",
)


@dataclass(frozen=True)
class LearnedConfig(ExtendedConfig):
    """``extended``'s parameters, plus the weights file (empty: the shipped one), the MLP's share
    of the walking prior and where the time to transfer ends a walking reach."""

    name: str = "learned"
    description: str = ("extended, its prior (walking, and standing before a reach) half an MLP and trees (others once the "
                         "approach hesitated) and its walking end a learnt time to transfer (on the hand and chest)")
    weights_file: str = ""
    #: the walking prior is this share of the learnt one (the mean of the MLP's and the trees')
    #: and the rest extended's linear prior. On dev renders (seeds 0, 2) the MLP alone got
    #: 48-49 % in the coarse box end to end (the linear prior 61 %) and half of each 60-63 %,
    #: with the lead figures as good or better; with the trees 0.5 stays best on CV
    mlp_share: float = 0.5
    #: a walking person's reach ends once the estimated time to the transfer is this short (s). In
    #: a 5-fold CV on dev 0-249 (docs/learned.md) 0.0 s put 84.4 % of the ends inside 10 cm (0.03 s:
    #: 83.1 %, -0.03 s: 79.0 %). Weights without a time-to-transfer network: extended's end test
    end_ttt_s: float = 0.0
    #: the walking prior may not move faster than this (m/s): where the person will hand over
    #: moves slowly, a faster jump is the tracking's. End to end on the dev renders 1 m/s gave
    #: the coarse box +3-6 points and converged in 25-29 % of the movement instead of 46-50 %;
    #: on CV 0-249 coarse +1, 0.5 s ahead -1 point
    max_prior_speed_mps: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0.0 <= self.mlp_share <= 1.0:
            raise ValueError(f"learned config {self.name!r}: mlp_share must be in 0..1, got {self.mlp_share}")
        if not -1.0 <= self.end_ttt_s <= 2.0:
            raise ValueError(f"learned config {self.name!r}: end_ttt_s must be in -1..2 s, got {self.end_ttt_s}")
        if not 0.0 < self.max_prior_speed_mps <= 1000.0:
            raise ValueError(f"learned config {self.name!r}: max_prior_speed_mps must be in (0, 1000], got {self.max_prior_speed_mps}")
        if self.weights_file:
            load_mlp(Path(self.weights_file))  # a missing or corrupt file is a one-line error here, not in a task


@dataclass(frozen=True)
class Mlp:
    """An ensemble of K MLPs (tanh hidden layers, a linear output) on standardized inputs:
    ``mlp(x)`` is their mean, ``mlp.members(x)`` each one's output. Layer k's weights are
    (K, n_in, n_out) and its biases (K, n_out)."""

    mean: np.ndarray
    scale: np.ndarray
    layers: tuple[tuple[np.ndarray, np.ndarray], ...]

    def members(self, x: np.ndarray) -> np.ndarray:
        """(K, n_out): each member's output for one input (n_in,)."""
        # a stack of (1, n) rows through matmul: half of einsum's time at these sizes
        a = ((x - self.mean) / self.scale)[None, None, :]
        for w, b in self.layers[:-1]:
            a = np.tanh(a @ w + b[:, None, :])
        w, b = self.layers[-1]
        return (a @ w)[:, 0, :] + b

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return ensemble_mean(self.members(x))

    def arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        return ({f"{prefix}mean": self.mean, f"{prefix}scale": self.scale}
                | {f"{prefix}w{k}": w for k, (w, _) in enumerate(self.layers)}
                | {f"{prefix}b{k}": b for k, (_, b) in enumerate(self.layers)})

    def save(self, path: Path, provenance: dict, spread: SpreadModel | None = None, time_to_transfer: Mlp | None = None,
             trees: Trees | None = None, hesitant: OtpModels | None = None) -> None:
        """This MLP (OTP - hand), optionally with the spread model, the time-to-transfer MLP, the
        trees (OTP - hand) and the models for a hesitant approach."""
        arrays = self.arrays()
        if spread is not None:
            arrays |= {"spread_sigma": spread.sigma_m, "spread_scale_90": np.float64(spread.scale_90)}
        if time_to_transfer is not None:
            arrays |= time_to_transfer.arrays(TTT_PREFIX)
        if trees is not None:
            arrays |= trees.arrays()
        if hesitant is not None:
            arrays |= hesitant.arrays(HESITANT_PREFIX)
        np.savez_compressed(path, provenance=np.array(json.dumps(provenance, indent=1)), **arrays)


def ensemble_mean(members: np.ndarray) -> np.ndarray:
    """The mean over axis 0, as ``np.mean`` computes it (the same sum), without its overhead."""
    return np.add.reduce(members, axis=0) / len(members)


def mean_and_std(members: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mean and (population) std over axis 0, as ``np.mean`` and ``np.std`` compute them
    (the same sums), in less than half their time on a (5, 3) array (13 against 29 µs)."""
    mean = ensemble_mean(members)
    d = members - mean
    return mean, np.sqrt(np.add.reduce(d * d, axis=0) / len(members))


TTT_PREFIX = "ttt_"  # the time-to-transfer MLP's arrays in a weights file
TREES_PREFIX = "trees_"  # the trees'
HESITANT_PREFIX = "hesitant_"  # the hesitant models': their MLP's, trees' and linear prior's arrays after it


@dataclass(frozen=True)
class Trees:
    """Gradient-boosted regression trees, all of depth D with vector leaves: ``trees(x)`` is
    ``baseline`` plus, for each tree, the leaf that ``x`` reaches. Tree t's node p of level d is
    at column 2^d - 1 + p of ``feature`` and ``threshold`` (T, 2^D - 1): x goes right if
    x[feature] > threshold (a node that does not split has an infinite threshold), and the child
    of node p is node 2p or 2p + 1. ``leaf`` is (T, 2^D, n_out)."""

    baseline: np.ndarray
    feature: np.ndarray
    threshold: np.ndarray
    leaf: np.ndarray

    @property
    def depth(self) -> int:
        return int(self.leaf.shape[1]).bit_length() - 1

    @cached_property
    def _levels(self) -> list[tuple[np.ndarray, np.ndarray]]:
        # level by level, flat: tree t's node p of level d at t * 2^d + p, so that all trees
        # step down a level in one gather (about 15 us for 200 trees of depth 6)
        return [(np.ascontiguousarray(self.feature[:, 2**d - 1 : 2 ** (d + 1) - 1]).ravel(),
                 np.ascontiguousarray(self.threshold[:, 2**d - 1 : 2 ** (d + 1) - 1]).ravel()) for d in range(self.depth)]

    @cached_property
    def _leaf_flat(self) -> np.ndarray:
        return self.leaf.reshape(-1, self.leaf.shape[2])

    @cached_property
    def _rows(self) -> np.ndarray:
        return np.arange(len(self.feature))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(n_out,): the prediction for one input (n_in,)."""
        node = self._rows  # at level d: t * 2^d + p
        for feature, threshold in self._levels:
            node = 2 * node + (x.take(feature.take(node)) > threshold.take(node))
        return self.baseline + self._leaf_flat.take(node, axis=0).sum(axis=0)

    def arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        return {f"{prefix}{TREES_PREFIX}{k}": getattr(self, k) for k in TREES_ARRAYS}


TREES_ARRAYS = ("baseline", "feature", "threshold", "leaf")


@dataclass(frozen=True)
class OtpModels:
    """What makes a walking prior: the OTP - hand networks, the trees on the same features and
    ``extended``'s linear prior (``walking_weights``, (14, 3))."""

    mlp: Mlp
    trees: Trees | None
    walking_weights: np.ndarray

    def arrays(self, prefix: str) -> dict[str, np.ndarray]:
        trees = {} if self.trees is None else self.trees.arrays(prefix)
        return self.mlp.arrays(prefix) | trees | {f"{prefix}walking_weights": np.asarray(self.walking_weights, float)}


def _read_mlp(f, prefix: str = "") -> Mlp:
    n = 0
    while f"{prefix}w{n}" in f.files:
        n += 1
    return Mlp(f[f"{prefix}mean"], f[f"{prefix}scale"], tuple((f[f"{prefix}w{k}"], f[f"{prefix}b{k}"]) for k in range(n)))


#: the modes of a step the spread tells apart (rows of SpreadModel.sigma_m)
WALKING, STANDING, ENDED = 0, 1, 2


@dataclass(frozen=True)
class SpreadModel:
    """The predicted 90 % region of a step: an axis-aligned ellipsoid around the prediction with
    half-axes ``scale_90 * sigma`` (m), where per axis ``sigma = sigma_m[mode] + sigma_m[3] *
    ensemble std`` (the members' spread of the walking prior, 0 otherwise). ``sigma_m`` (4, 3) is
    the median absolute error's fit on cross-validated dev predictions, ``scale_90`` the factor
    that puts 90 % of those frames inside (errors are heavy-tailed: about 4.6, not a Gaussian's
    3.7)."""

    sigma_m: np.ndarray
    scale_90: float

    def half_axes(self, mode: int, ensemble_std: np.ndarray) -> np.ndarray:
        return self.scale_90 * (self.sigma_m[mode] + self.sigma_m[3] * ensemble_std)


@dataclass(frozen=True)
class Weights:
    """A weights file's models: the OTP - hand networks; optionally the spread model, the
    time-to-transfer networks (features -> s, clipped at 1.5 s), the trees (features -> OTP -
    hand) and the models for a hesitant approach."""

    mlp: Mlp
    spread: SpreadModel | None = None
    time_to_transfer: Mlp | None = None
    trees: Trees | None = None
    hesitant: OtpModels | None = None


def load_weights(path: Path) -> Weights:
    """The models in ``path`` (``Mlp.save``); ValueError (one line) if it does not hold them. Read
    once per version of the file: every reach builds a predictor."""
    path = Path(path).resolve()
    try:
        stat = path.stat()
    except OSError as exc:
        raise ValueError(f"{path}: not learned-predictor weights ({exc})") from None
    return _load(str(path), stat.st_mtime_ns, stat.st_size)


def load_mlp(path: Path) -> Mlp:
    return load_weights(path).mlp


def load_spread(path: Path) -> SpreadModel | None:
    return load_weights(path).spread


def load_time_to_transfer(path: Path) -> Mlp | None:
    return load_weights(path).time_to_transfer


@lru_cache(maxsize=4)
def _load(path: str, _mtime_ns: int, _size: int) -> Weights:
    try:
        with np.load(path, allow_pickle=False) as f:
            mlp = _read_mlp(f)
            spread = SpreadModel(f["spread_sigma"], float(f["spread_scale_90"])) if "spread_sigma" in f.files else None
            ttt = _read_mlp(f, TTT_PREFIX) if f"{TTT_PREFIX}mean" in f.files else None
            trees = _read_trees(f)
            hesitant = None
            if f"{HESITANT_PREFIX}mean" in f.files:
                hesitant = (_read_mlp(f, HESITANT_PREFIX), _read_trees(f, HESITANT_PREFIX),
                            f[f"{HESITANT_PREFIX}walking_weights"])
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"{path}: not learned-predictor weights ({exc})") from None
    for net, n_out in ((mlp, 3), (ttt, 1), (hesitant and hesitant[0], 3)):
        if net is not None and (not net.layers or net.mean.shape != (len(FEATURE_NAMES),)
                                or net.layers[0][0].shape[1:2] != net.mean.shape or net.layers[-1][0].shape[2] != n_out):
            raise ValueError(f"{path}: a network on {net.mean.shape} features, expected {len(FEATURE_NAMES)} features "
                             f"and {n_out} output{'s' if n_out > 1 else ''}")
    if spread is not None and (spread.sigma_m.shape != (4, 3) or not np.isfinite(spread.sigma_m).all()
                               or (spread.sigma_m < 0).any() or not 0 < spread.scale_90 < 100):
        raise ValueError(f"{path}: bad spread model (sigma {spread.sigma_m.shape}, scale {spread.scale_90})")
    if hesitant is not None:
        net, raw_trees, prior = hesitant
        if not (prior.shape == (14, 3) and prior.dtype.kind == "f" and np.isfinite(prior).all()):
            raise ValueError(f"{path}: bad hesitant linear prior ({prior.shape} {prior.dtype}, expected (14, 3) finite)")
        hesitant = OtpModels(net, None if raw_trees is None else _checked_trees(path, *raw_trees), prior)
    return Weights(mlp, spread, ttt, None if trees is None else _checked_trees(path, *trees), hesitant)


def _read_trees(f, prefix: str = "") -> tuple | None:
    if f"{prefix}{TREES_PREFIX}leaf" not in f.files:
        return None
    return tuple(f[f"{prefix}{TREES_PREFIX}{k}"] for k in TREES_ARRAYS)


def _checked_trees(path: str, baseline, feature, threshold, leaf) -> Trees:
    n_trees, n_leaves = leaf.shape[:2] if leaf.ndim == 3 else (0, 0)
    if (n_trees == 0 or n_leaves & (n_leaves - 1) or leaf.shape[2] != 3 or baseline.shape != (3,)
            or feature.shape != (n_trees, n_leaves - 1) or threshold.shape != feature.shape or feature.dtype.kind not in "iu"
            or {threshold.dtype.kind, leaf.dtype.kind, baseline.dtype.kind} != {"f"}
            or not 0 <= feature.min() <= feature.max() < len(FEATURE_NAMES) or np.isnan(threshold).any()
            or not (np.isfinite(leaf).all() and np.isfinite(baseline).all())):
        raise ValueError(f"{path}: bad trees (leaves {leaf.shape}, nodes {feature.shape} {feature.dtype}, "
                         f"threshold {threshold.shape}, baseline {baseline.shape})")
    return Trees(baseline, feature.astype(np.intp), threshold, leaf)


def provenance(path: Path = LEARNED_WEIGHTS) -> dict:
    """What trained the weights in ``path``: data, split, seed, figures."""
    with np.load(path, allow_pickle=False) as f:
        return json.loads(str(f["provenance"]))


class ReachFeatures:
    """The MLP's inputs, kept up to date sample by sample (causal). Samples that jump faster than
    a hand can move are left out, as ``extended`` does."""

    def __init__(self, max_speed_mps: float = 6.0, max_rejected: int = 3) -> None:
        self.hand = _Track(max(FEATURE_LAGS_S) + 0.1, max_speed_mps, max_rejected)
        self.chest = _Track(CHEST_VELOCITY_S, max_speed_mps, max_rejected)

    def add(self, t: float, hand: np.ndarray | None, chest: np.ndarray | None) -> None:
        """A frame's hand and chest; None: not seen (its track keeps the last)."""
        if hand is not None:
            self.hand.add(t, hand)
        if chest is not None:
            self.chest.add(t, chest)

    def vector(self, robot: np.ndarray) -> np.ndarray:
        """(len(FEATURE_NAMES),) features; needs one sample added."""
        t, *h = self.hand.samples[-1]
        h, c = np.asarray(h), self.chest.last
        rel = h - c
        then = [t - lag for lag in FEATURE_LAGS_S]
        hands = np.array([point_at(self.hand.samples, s) for s in then])  # (lags, 3)
        chests = np.array([point_at(self.chest.samples, s) for s in then])
        recent = [s for s in self.hand.samples if s[0] >= t - HAND_VELOCITY_S - 1e-9]
        return np.concatenate([h - robot, c - robot, least_squares_velocity(self.chest.samples)[:2], rel,
                               (rel - (hands - chests)).ravel(), least_squares_velocity(recent)])


def point_at(samples, t: float) -> tuple[float, float, float]:
    """The latest sample's point at or before ``t`` (the oldest one's if none is)."""
    for s in reversed(samples):
        if s[0] <= t + 1e-9:
            return s[1:]
    return samples[0][1:]


#: the approach has hesitated if, within the last HESITATION_WINDOW_S, the chest came less than
#: STALL_M nearer the robot in STALL_S or went RETREAT_M back from its nearest (horizontally)
HESITATION_WINDOW_S = 4.0
STALL_S, STALL_M = 1.5, 0.3
RETREAT_M = 0.1
HESITATION_STEP_S = 0.1  # the chest's distance is sampled this often


class Hesitation:
    """Whether a person's approach has hesitated, from the chest's horizontal distance to the
    robot (m): a stall or a step back within the last ``HESITATION_WINDOW_S``. Once it has, it
    counts as hesitated for ``HESITATION_WINDOW_S`` more: a person who walks on after a pause is
    still a hesitant one. On the motion files a stall comes in the 3 s before the transfer in 5 %
    of dev's walk-by motions and 71 % of dev-variation's. ``approached``: the chest has come
    ``STALL_M`` nearer since it was first seen (a person standing all along has not: the paper's
    setting)."""

    def __init__(self) -> None:
        self.samples: deque[tuple[float, float]] = deque()  # (t s, distance m)
        self.until = -math.inf
        self.approached = False

    def add(self, t: float, distance_m: float) -> None:
        if self.samples and t < self.samples[-1][0] + HESITATION_STEP_S - 1e-9:
            return
        self.samples.append((t, distance_m))
        while self.samples[0][0] < t - HESITATION_WINDOW_S:
            self.samples.popleft()
        # the stall began when the chest was last STALL_M farther out (or the window's start)
        farther = next((s for s, d in reversed(self.samples) if d >= distance_m + STALL_M), None)
        self.approached = self.approached or farther is not None
        began = self.samples[0][0] if farther is None else farther
        if t - began > STALL_S or distance_m - min(d for _, d in self.samples) > RETREAT_M:
            self.until = t + HESITATION_WINDOW_S

    def hesitated(self, t: float) -> bool:
        return t <= self.until


class LearnedPredictor(ExtendedPredictor):
    """``extended``, whose walking prior is (partly) hand + mlp(features) and whose walking end
    is the time-to-transfer MLP's, each step with its spread when the weights file has a spread
    model. With hesitant models in the weights, the prior is theirs while the approach has
    hesitated; the time to the transfer stays the walk-by one (trained on hesitant people too, it
    ended their reaches worse: docs/learned.md)."""

    def __init__(self, config: LearnedConfig, robot_position, human_position) -> None:
        super().__init__(config, robot_position, human_position)
        w = load_weights(Path(config.weights_file) if config.weights_file else LEARNED_WEIGHTS)
        self.spread_model, self.time_to_transfer = w.spread, w.time_to_transfer
        self.walk_by = OtpModels(w.mlp, w.trees, self.walking_weights)
        self.hesitant = w.hesitant
        self.hesitation = Hesitation()
        self._hesitant_now = False  # the prior comes from the hesitant models
        self._hesitant_told = False  # ... as the last step that could carry an event said
        self.features = ReachFeatures(config.max_hand_speed_mps, config.max_rejected)
        #: what the latest step's spread was computed from: (mode, the walking prior's ensemble
        #: std in m); otpviz fit fits the spread model on these
        self.spread_inputs: tuple[int, np.ndarray] = (STANDING, np.zeros(3))
        self._ensemble_std: np.ndarray | None = None
        self._x: np.ndarray | None = None  # this step's features, once the walking prior computed them
        self._ttt: float | None = None  # this step's time-to-transfer estimate (s), while predicting a walker
        self._prior: tuple[float, np.ndarray] | None = None  # (t, the walking prior then)

    def _observe(self, t: float, hand: np.ndarray, chest: np.ndarray | None):
        self.features.add(t, hand, None)  # the chest: by _add_chest
        self._ensemble_std = self._ttt = None
        return super()._observe(t, hand, chest)

    def update(self, t: float, hand_position, body_position=None) -> PredictionStep:
        step = super().update(t, hand_position, body_position)
        if step.phase is not Phase.IDLE and self._hesitant_now != self._hesitant_told:
            self._hesitant_told = self._hesitant_now
            step = self.last = replace(step, events=(*step.events, Event.HESITATED if self._hesitant_now
                                                     else Event.HESITATION_OVER))
        return step

    def _add_chest(self, t: float, chest: np.ndarray | None) -> None:
        self.features.add(t, None, chest)
        if chest is not None:
            self.hesitation.add(t, float(np.hypot(*(chest[:2] - self.robot[:2]))))
        super()._add_chest(t, chest)

    def _models(self) -> OtpModels:
        """The models for this step's prior: the hesitant ones once the approach has hesitated,
        and for a person who has stood since first seen (the walk-by models never saw one)."""
        gate = self.hesitation
        self._hesitant_now = self.hesitant is not None and (gate.hesitated(self.t_last) or not gate.approached)
        return self.hesitant if self._hesitant_now else self.walk_by

    def _walking_prior(self, hand: np.ndarray, c: np.ndarray, v_c: np.ndarray) -> np.ndarray:
        """The learnt prior (robot frame, m), for a walker and for a standing person before a reach."""
        share, models = self.config.mlp_share, self._models()
        self._x = self.features.vector(self.robot)
        if self.time_to_transfer is not None and self.started is not None:  # shown while predicting
            self._ttt = float(self.time_to_transfer(self._x)[0])
        learnt, std = mean_and_std(models.mlp.members(self._x))  # OTP - hand
        self._ensemble_std = share * std
        if models.trees is not None:
            learnt = 0.5 * (learnt + models.trees(self._x))
        learnt = hand + learnt
        prior = share * learnt + (1.0 - share) * linear_prior(self.robot, c, v_c, hand, models.walking_weights)
        if self._prior is not None:
            prior = limit_speed(self._prior[1], prior, self.t_last - self._prior[0], self.config.max_prior_speed_mps)
        self._prior = (self.t_last, prior)
        return prior

    def _standing_step(self, t, c, v_c, rel, events):
        """A standing person before a reach: the learnt prior, not extended's half-way point. A
        hesitant person pauses or steps back on the way, and where they will hand over still
        follows from where they are and what the hand does (dev-variation's files: the coarse box
        22 -> 29 %, 0.5 s ahead 29 / 55 -> 37 / 63 %). A person who has stood since first seen
        (the paper's setting) gets it only from hesitant models: walk-by ones never saw such a
        person (on the paper's synthetic handovers their prior left the coarse box on 5 of 80
        more than the half-way point did). A reach, once it starts, is extended's."""
        if self.t0 is not None or not (self.hesitation.approached or self.hesitant is not None):
            return super()._standing_step(t, c, v_c, rel, events)
        prior = self._walking_prior(self.hand.last, c, v_c)
        return prior, 0.0, None, prior

    def _walking_end(self, hand: np.ndarray, prediction: np.ndarray) -> bool:
        """The transfer is now: near the robot (as extended's test), the estimated time to it has
        run down to ``end_ttt_s``. Called right after the walking prior (its estimate)."""
        if self.time_to_transfer is None:
            return super()._walking_end(hand, prediction)
        return self._near_robot(hand) and self._ttt <= self.config.end_ttt_s

    def coast(self, t: float, body_position=None) -> PredictionStep:
        """The last step held, its time to the transfer counted down since (s). A hand last seen
        near the robot that is then lost has mostly left the view beside the robot, where it hands
        over: the reach ends when the count reaches ``end_ttt_s``, at the last prediction (the hand
        last seen is behind it). So for a walker and for a standing person before a reach (the
        chest of a person leaving the view stops moving); a standing person's reach ends as
        extended's does. Dev renders, seed 0: 8 % of the predictions never ended with the count
        for walkers alone, 6 % with it for both."""
        step = super().coast(t, body_position)
        if self._ttt is None or self.phase is Phase.ENDED or self.t0 is not None:
            return step
        left = self._ttt - max(t - self.t_last, 0.0)
        if not (self._near_robot(self.hand.last) and left <= self.config.end_ttt_s):
            return replace(step, time_to_transfer_s=left)
        self.phase = Phase.ENDED
        self.last = replace(step, phase=Phase.ENDED, events=(Event.END_TIME,), time_to_transfer_s=left)
        return self.last

    def _withdraw(self) -> None:
        super()._withdraw()
        self._ttt = None  # no count down to a transfer while no prediction stands

    def _time_to_transfer(self) -> float | None:
        return self._ttt

    def _spread(self, walking: bool) -> np.ndarray | None:
        std = np.zeros(3) if self._ensemble_std is None else self._ensemble_std
        mode = ENDED if self.phase is Phase.ENDED else WALKING if walking else STANDING
        self.spread_inputs = (mode, std)
        return None if self.spread_model is None else self.spread_model.half_axes(mode, std)
