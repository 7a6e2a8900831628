"""``otpviz fit``: train ``learned``'s models on motion folders in the dataset format.

What is fitted (each from the same training rows, :mod:`otpviz.training.samples`): an ensemble of
networks and gradient-boosted trees for OTP - hand over the last second and a half before the
transfer (the predictor averages the two), and a second ensemble for the time to the transfer.
Hesitant motions (``--hesitant``) train a second set of OTP models and linear prior with the
walk-by ones, for the predictor to use once an approach has hesitated; the first set and the
time to the transfer are trained on the walk-by motions alone. The motions' own files are used
as recorded and in noisy, turned copies; with ``renders`` each trained-on motion is also
rendered from its skeleton (``otpviz synth``) and tracked by the depth pipeline, so the models
see the tracker's errors.

Figures: a ``folds``-fold cross-validation by motion on the trained-on motions (each fold's models
and linear prior fitted on the other folds), and the final models on the held-out motions (the
last ``hold_out`` given, never trained on). The spread model is fitted on the cross-validated
predictions, so it is calibrated on motions the models did not see. Everything goes into the
weights file's provenance; ``otpviz eval -c learned:weights_file=W.npz`` runs the models and
counts its scores on trained-on motions.
"""

from __future__ import annotations

import tempfile
from collections import Counter
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from otpviz import __version__
from otpviz.evaluation.datasets import Motion, find_motion_files, load_motion
from otpviz.evaluation.metrics import summarize
from otpviz.evaluation.parallel import default_workers, fan_out, render_all
from otpviz.evaluation.recordings import tracked_motion
from otpviz.evaluation.runner import evaluate
from otpviz.geometry import Intrinsics
from otpviz.prediction.extended import ExtendedConfig
from otpviz.prediction.learned import (
    FEATURE_NAMES, HESITATION_WINDOW_S, RETREAT_M, STALL_M, STALL_S, LearnedConfig, LearnedPredictor, OtpModels, SpreadModel,
    Weights,
)
from otpviz.sidecars import DataError
from otpviz.sources.synthetic import plan_renders
from otpviz.training import models, samples
from otpviz.training.linear_prior import fit_linear_prior
from otpviz.types import Phase

EPOCHS = 150  # the OTP networks'
TTT_EPOCHS = 60  # the time-to-transfer networks', at EPOCHS (scaled with --epochs)
TTT_SEED_OFFSET = 50  # their seeds: the OTP networks' plus this
#: each trained-on motion is rendered once with each of these noise seeds and tracked (two seeds,
#: 2 and 3, did no better end to end than one); the other seeds are left for end-to-end checks
RENDER_SEEDS = (2,)
RENDER_RESOLUTION, RENDER_FPS = (424, 240), 30  # otpviz synth's defaults
FOLDS = 5

#: ``progress(label, total)``: a context whose value has ``update(n)`` (typer's progress bar)
Progress = Callable[[str, int], AbstractContextManager]


class _Quiet:
    def update(self, n: int) -> None:
        pass


def quiet(label: str, total: int) -> AbstractContextManager:
    return nullcontext(_Quiet())


@dataclass(frozen=True)
class FitSettings:
    epochs: int = EPOCHS
    seed: int = 0
    renders: bool = True  # also train on rendered-and-tracked copies (needs <name>_skeleton.npz)
    hold_out: int = 0  # the last this many motions given are scored, never trained on
    folds: int = FOLDS

    @property
    def ttt_epochs(self) -> int:
        return max(1, round(self.epochs * TTT_EPOCHS / EPOCHS))


@dataclass
class TrainingData:
    """The motions to train on and to hold out (valid, with a chest track), and what was left out."""

    train: list[Motion]
    held_out: list[Motion]
    files: dict[str, Path]  # motion name -> its hand CSV
    left_out: dict[str, str]  # motion name -> why it was not used
    hesitant: frozenset[str] = frozenset()  # names of the trained-on motions given as hesitant

    def inputs(self) -> list[Path]:
        """Every file a fit may read: each motion's CSV, sidecar, chest track and skeleton."""
        return [p for name, csv in self.files.items()
                for p in (csv, csv.with_suffix(".json"), csv.with_name(f"{name}_chest.csv"), self.skeleton(name))]

    def skeleton(self, name: str) -> Path:
        return self.files[name].with_name(f"{name}_skeleton.npz")

    @property
    def folders(self) -> list[str]:
        return list(dict.fromkeys(p.parent.name for p in self.files.values()))


def split(paths: list[Path], hold_out: int, folds: int = FOLDS, hesitant: list[Path] = ()) -> TrainingData:
    """The motions of ``paths`` (files or folders, in the order given, each folder in natural
    order; a motion named twice counts once): the last ``hold_out`` held out, the others trained
    on, those not valid or without a chest track left out. The motions of ``hesitant`` are trained
    on too, marked hesitant (never held out). DataError (one line) if a file cannot be read or too
    few motions are left to cross-validate."""
    files = list(dict.fromkeys(p.resolve() for p in find_motion_files(paths)))
    if not 0 <= hold_out < len(files):
        raise DataError(f"--hold-out {hold_out}: must be in 0..{len(files) - 1} ({len(files)} motions found)")
    held_names = {p.stem for p in files[len(files) - hold_out:]}
    hesitant_files = [p for p in dict.fromkeys(p.resolve() for p in find_motion_files(list(hesitant))) if p not in files]
    files += hesitant_files
    motions = [load_motion(p) for p in files]
    twice = [n for n, c in Counter(m.name for m in motions).items() if c > 1]
    if twice:
        raise DataError(f"{twice[0]}: two motions of this name in different folders; models list motions by name")
    left_out = {m.name: "marked invalid" if not m.valid else "no chest track (<name>_chest.csv)"
                for m in motions if not (m.valid and m.chest is not None)}
    usable = [m for m in motions if m.name not in left_out]
    train = [m for m in usable if m.name not in held_names]
    held = [m for m in usable if m.name in held_names]
    if len(train) < 2 * folds:
        raise DataError(f"{', '.join(map(str, paths))}: {len(train)} valid motions with a chest track to train on; "
                        f"{folds}-fold cross-validation needs at least {2 * folds}")
    return TrainingData(train, held, {p.stem: p for p in files}, left_out,
                        frozenset(p.stem for p in hesitant_files) - left_out.keys())


def check_renderable(data: TrainingData) -> None:
    """DataError unless every trained-on motion has a skeleton to render."""
    for m in data.train:
        if not data.skeleton(m.name).exists():
            raise DataError(f"{data.skeleton(m.name)}: no skeleton to render; pass --no-renders to train on the motion "
                            "files alone")


def tracked_renders(data: TrainingData, seeds=RENDER_SEEDS, workers: int | None = None,
                    progress: Progress = quiet) -> dict[str, list[Motion]]:
    """Each trained-on motion as the depth pipeline sees it, once per noise seed: its skeleton
    rendered (as ``otpviz synth --suite dynamic``) into a temporary folder and tracked
    (:func:`otpviz.evaluation.recordings.tracked_motion`). Name -> [one Motion a seed]."""
    intr = Intrinsics.d435_depth(*RENDER_RESOLUTION)
    workers = workers or default_workers()
    names = {m.name for m in data.train}
    folders = list(dict.fromkeys(data.files[m.name].parent for m in data.train))
    out: dict[str, list[Motion]] = {}
    for seed in seeds:
        with tempfile.TemporaryDirectory() as tmp:
            jobs = [j for f in folders for j in plan_renders(Path(tmp), RENDER_FPS, seed, suite="dynamic", dataset=f)
                    if j[0].stem in names]
            with progress(f"rendering {len(jobs)} motions (noise seed {seed})", len(jobs)) as bar:
                _, failures = render_all(jobs, intr, RENDER_FPS, seed, workers, on_done=lambda _: bar.update(1))
            if failures:
                raise DataError(failures[0].message)
            paths = [p for p, _ in jobs]
            with progress(f"tracking {len(paths)} renders", len(paths)) as bar:
                tracked, failures = fan_out(tracked_motion, paths, [p.stem for p in paths], workers,
                                            on_done=lambda _: bar.update(1))
            if failures:
                raise DataError(failures[0].message)
            for m in tracked:
                out.setdefault(m.name, []).append(m)
    return out


def train_all(motions, settings: FitSettings, net_seed: int, tracked=None, hesitant: frozenset[str] = frozenset()) -> Weights:
    """The OTP ensemble, the time-to-transfer ensemble and the OTP trees trained on the walk-by
    ``motions`` (those not named in ``hesitant``), and their tracked renders in ``tracked``; if
    ``hesitant`` names any of them, the hesitant models trained on all of them. One pass of
    training rows serves both: a walk-by motion's rows are the same either way as long as the
    walk-by motions come first (as :func:`split` orders them; the noise is drawn motion by
    motion)."""
    walk_by = np.array([m.name not in hesitant for m in motions])
    xb, yb, xt, ts, jx, jt = samples.samples(motions, settings.seed, tracked)
    x, y, xt, ts = xb[walk_by[jx]], yb[walk_by[jx]], xt[walk_by[jt]], ts[walk_by[jt]]
    both = None
    if not walk_by.all():
        both = OtpModels(models.train(xb, yb, net_seed, settings.epochs), models.fit_trees(xb, yb),
                         fit_linear_prior(motions, ExtendedConfig()))
    return Weights(models.train(x, y, net_seed, settings.epochs), None,
                   models.train(xt, ts, net_seed + TTT_SEED_OFFSET, settings.ttt_epochs), models.fit_trees(x, y), both)


def save_weights(w: Weights, path: Path, spread: SpreadModel | None = None, provenance: dict | None = None) -> Path:
    w.mlp.save(path, provenance or {}, spread, w.time_to_transfer, w.trees, w.hesitant)
    return path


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


def scores(cfg: LearnedConfig, motions) -> list:
    """Each motion's protocol score for ``learned`` so configured."""
    return evaluate(motions, [cfg]).scores[cfg.name]


def headline(motion_scores: list) -> dict:
    """The key figures, in % (convergence: of the movement, median over motions)."""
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


def fold_indices(n: int, settings: FitSettings) -> list[np.ndarray]:
    return np.array_split(np.random.default_rng(settings.seed).permutation(n), settings.folds)


def cross_validation(data: TrainingData, settings: FitSettings, work: Path, tracked=None,
                     on_fold: Callable[[], None] = lambda: None) -> tuple[list[tuple[LearnedConfig, list]], SpreadModel]:
    """([(fold k's ``learned``, the trained-on motions it did not see)], the spread model fitted on
    their predictions). Fold k's models and linear prior (``extended``'s, refitted: the shipped
    one saw every fold) were trained on the other folds (and their tracked renders in
    ``tracked``); its weights files go to ``work``."""
    dev, folded = data.train, []
    for k, fold in enumerate(fold_indices(len(dev), settings)):
        test = set(fold.tolist())
        train_on = [m for i, m in enumerate(dev) if i not in test]
        nets = train_all(train_on, settings, settings.seed + 100 * (k + 1), tracked, data.hesitant)
        walk_by = [m for m in train_on if m.name not in data.hesitant]
        prior = tuple(map(tuple, fit_linear_prior(walk_by, ExtendedConfig())))
        folded.append((nets, prior, [dev[i] for i in sorted(test)]))
        on_fold()
    # weights are cached by file: every model gets a file of its own
    unspread = [(config(save_weights(nets, work / f"fold{k}.npz"), prior), ms) for k, (nets, prior, ms) in enumerate(folded)]
    spread = models.fit_spread(*(np.concatenate(a) for a in zip(*(spread_samples(c, ms) for c, ms in unspread))))
    return [(config(save_weights(nets, work / f"fold{k}_spread.npz", spread), prior), ms)
            for k, (nets, prior, ms) in enumerate(folded)], spread


def fit(data: TrainingData, settings: FitSettings, workers: int | None = None,
        progress: Progress = quiet) -> tuple[Weights, SpreadModel, dict]:
    """The final models (trained on every trained-on motion), the spread model fitted on the
    cross-validated predictions, and their provenance."""
    tracked = tracked_renders(data, workers=workers, progress=progress) if settings.renders else None
    with tempfile.TemporaryDirectory() as tmp, \
            progress(f"training on {len(data.train)} motions: {settings.folds} folds, then all", settings.folds + 1) as bar:
        work = Path(tmp)
        folds, spread = cross_validation(data, settings, work, tracked, on_fold=lambda: bar.update(1))
        cv_scores = [s for cfg, ms in folds for s in scores(cfg, ms)]
        cv = headline(cv_scores)
        # walk-by and hesitant motions (dev, dev-variation) apart: a model can help one and hurt the other
        folder_of = {name: p.parent.name for name, p in data.files.items()}
        cv_by_folder = {f: headline([s for s in cv_scores if folder_of[s.name] == f]) for f in data.folders} \
            if len(data.folders) > 1 else None
        nets = train_all(data.train, settings, settings.seed, tracked, data.hesitant)
        bar.update(1)
        held = headline(scores(config(save_weights(nets, work / "final.npz", spread)), data.held_out)) if data.held_out else None
    return nets, spread, provenance(data, settings, spread, cv, held, cv_by_folder)


def provenance(data: TrainingData, settings: FitSettings, spread: SpreadModel, cv: dict, held: dict | None,
               cv_by_folder: dict | None = None) -> dict:
    s = settings
    renders = (f"; and each motion rendered from its skeleton (otpviz synth {RENDER_RESOLUTION[0]}x{RENDER_RESOLUTION[1]} at "
               f"{RENDER_FPS} fps, noise seed{'s' * (len(RENDER_SEEDS) > 1)} {', '.join(map(str, RENDER_SEEDS))}) and tracked "
               "by the depth pipeline") if s.renders else "; no renders"
    hesitant_folders = ", ".join(dict.fromkeys(data.files[n].parent.name for n in sorted(data.hesitant)))
    return {
        "data": f"{', '.join(data.folders)}: {len(data.train)} valid motions trained on"
                f"{f' ({len(data.hesitant)} hesitant: {hesitant_folders})' if data.hesitant else ''}, "
                f"{len(data.held_out)} held out (the last {s.hold_out} of DATA), {len(data.left_out)} left out",
        "split": f"{s.folds}-fold cross-validation by motion on the trained ones (permutation seed {s.seed}; each fold's "
                 "linear prior refitted on its training motions)",
        "seed": s.seed,
        "settings": asdict(s),
        "model": f"{models.MEMBERS} MLPs {len(FEATURE_NAMES)}-{models.HIDDEN}-{models.HIDDEN}-3 averaged, tanh; Adam lr "
                 f"{models.LEARNING_RATE}, L2 {models.L2}, {s.epochs} epochs of batches of {models.BATCH}; targets OTP - hand "
                 f"over the last {samples.TRAIN_WINDOW_S} s; averaged with {models.TREES} gradient-boosted trees of depth "
                 f"{models.TREE_DEPTH} on the same (learning rate {models.TREE_LEARNING_RATE}, at least {models.TREE_MIN_LEAF} "
                 f"frames a leaf, L2 {models.TREE_L2}, {models.TREE_BINS} quantile bins)",
        "hesitant_models": None if not data.hesitant else
            f"OTP networks, trees and linear prior as above, on all {len(data.train)} motions (the others on the "
            f"{len(data.train) - len(data.hesitant)} walk-by ones alone); used once the approach hesitated: within the "
            f"last {HESITATION_WINDOW_S:g} s the chest came less than {STALL_M:g} m nearer the robot in {STALL_S:g} s or "
            f"went {RETREAT_M:g} m back from its nearest; and for a person standing since first seen",
        "time_to_transfer_model": f"the same with 1 output, {s.ttt_epochs} epochs, seeds + {TTT_SEED_OFFSET}; target the time "
                                  f"to the transfer clipped at {samples.TTT_CLIP_S} s, from {samples.TTT_BEFORE_S} s before it "
                                  f"to {samples.TTT_AFTER_S} s after",
        "augmentation": f"{samples.NOISY_COPIES} copies of each motion, each turned about the vertical through the robot by "
                        f"U(-{samples.TURN_DEG:g}, {samples.TURN_DEG:g}) deg: hand noise {samples.HAND_NOISE_M} m, chest drift "
                        f"{samples.CHEST_DRIFT_M} m (correlation {samples.CHEST_DRIFT_S} s) and noise {samples.CHEST_NOISE_M} m, "
                        f"{samples.LOST_SHARE:.0%} of frames dropped" + renders,
        "figures_with": f"learned as configured (mlp_share {LearnedConfig().mlp_share}, end_ttt_s {LearnedConfig().end_ttt_s}, "
                        f"max_prior_speed_mps {LearnedConfig().max_prior_speed_mps}, withdraw_distance_m "
                        f"{LearnedConfig().withdraw_distance_m})",
        "features": list(FEATURE_NAMES),
        "trained_motions": sorted(m.name for m in data.train),  # otpviz eval says when it scores one of these
        "hesitant_motions": sorted(data.hesitant),  # of those, the ones only the hesitant models saw
        "held_out_motions": sorted(m.name for m in data.held_out),
        "spread": f"sigma per axis (rows walking, standing, ended, ensemble gain) = {np.round(spread.sigma_m, 4).tolist()} m, "
                  f"90 % region = {spread.scale_90:.3f} sigma; fitted on the cross-validated predictions",
        "cv": cv,
        "cv_by_folder": cv_by_folder,
        "held_out": held,
        "numpy": np.__version__,
        "otpviz": __version__,
    }
