"""``learned`` end to end on renders of dev motions, each scored by models that never saw it.

    .venv/bin/python docs/eval_renders_cv.py RENDERS_DIR [RENDERS_DIR ...] [--dataset DIR]

The shipped models (networks and trees) trained on the files of dev 0-249, so ``otpviz eval`` on
renders of those motions (``otpviz synth --motion ..._skeleton.npz``) scores them on motions whose
clean version they fitted. Here each render of 0-249 goes through the cross-validation fold of
docs/fit_learned.py that left its motion out (that fold's networks, trees, linear prior and the
spread fitted across the folds), and each render of 250-299 through the shipped weights. Prints
the issue's lines (fit_learned.headline, in %) for 0-249, 250-299 and all, per directory.

Trains the folds first, as fit_learned does, on the files and on renders of fit_learned's
RENDER_SEEDS (about 15 minutes), then tracks every recording (about 90 s for 291 renders at
424x240). A fold's models saw renders of the other folds' motions only, so renders of any seed
are fair to score. docs/learned.md ("End to end") has the figures.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import fit_learned as fl
from otpviz.evaluation.recordings import evaluate_recordings, find_recordings
from otpviz.prediction.learned import LearnedConfig

DEV = Path(__file__).resolve().parents[2] / "shared/datasets/dynamic-handover/dev"


def scores_by_fold(recordings: list[Path], folds: list[tuple[LearnedConfig, list]]) -> tuple[list, list]:
    """(scores of the renders of 0-249, each by its fold; scores of the others, by the shipped
    weights). A render is matched to its motion by name (``motion_normal_12.db3``)."""
    fold_of = {m.name: k for k, (_, ms) in enumerate(folds) for m in ms}
    trained, held = [], []
    for k, (cfg, _) in enumerate(folds):
        mine = [r for r in recordings if fold_of.get(r.stem) == k]
        if mine:
            trained += evaluate_recordings(mine, [cfg]).scores[cfg.name]
    others = [r for r in recordings if r.stem not in fold_of]  # 250-299 (and invalid motions, which are skipped)
    if others:
        cfg = LearnedConfig()
        held = evaluate_recordings(others, [cfg]).scores[cfg.name]
    return trained, held


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("renders", nargs="+", type=Path, help="directories of otpviz synth renders of dev motions")
    ap.add_argument("--dataset", type=Path, default=DEV, help="the dev folder the models train on")
    args = ap.parse_args()
    render_sets = [(d, find_recordings([d])) for d in args.renders]  # a bad directory fails before the training
    dev, _ = fl.dev_split(args.dataset)
    print(f"training the {fl.FOLDS} folds on {len(dev)} motions", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        folds, _ = fl.cross_validation(dev, Path(tmp), fl.tracked_renders(args.dataset, {m.name for m in dev}))
        for directory, recordings in render_sets:
            trained, held = scores_by_fold(recordings, folds)
            for label, s in (("0-249, by fold", trained), ("250-299, shipped", held), ("all", trained + held)):
                print(f"{directory} {label} ({len(s)} renders): {fl.headline(s) if s else '-'}", flush=True)


if __name__ == "__main__":
    main()
