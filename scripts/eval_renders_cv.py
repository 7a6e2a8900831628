"""``learned`` end to end on renders of dev and dev-variation motions, each scored by models that
never saw it.

    .venv/bin/python scripts/eval_renders_cv.py RENDERS_DIR [RENDERS_DIR ...] [--dataset DIR] [--hesitant DIR]

The shipped models trained on the files of dev 0-249 and dev-variation, so ``otpviz eval`` on
renders of those motions (``otpviz synth --suite dynamic --dataset ...``) scores them on motions
whose clean version they fitted. Here each render of a trained-on motion goes through the
cross-validation fold of ``otpviz fit`` that left its motion out (that fold's networks, trees,
linear priors and the spread fitted across the folds), and each render of dev 250-299 through the
shipped weights. Prints the key figures (in %) for the trained-on, the held-out and all, per
directory.

Trains the folds first, as ``otpviz fit DEV --hesitant DEV-VARIATION --hold-out 50`` does, on the
files and on renders of its render seeds (about 30 minutes), then tracks every recording (about
90 s for 291 renders at 424x240). A fold's models saw renders of the other folds' motions only, so
renders of any seed are fair to score.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from otpviz.evaluation.recordings import evaluate_recordings, find_recordings
from otpviz.prediction.learned import LearnedConfig
from otpviz.training.fit import FitSettings, cross_validation, headline, split, tracked_renders

DEV = Path(__file__).resolve().parents[2] / "shared/datasets/dynamic-handover/dev"
HESITANT = DEV.with_name("dev-variation")
SHIPPED = FitSettings(hold_out=50)  # how the shipped weights were fitted (docs/results.md)


def scores_by_fold(recordings: list[Path], folds: list[tuple[LearnedConfig, list]]) -> tuple[list, list]:
    """(scores of the renders of trained-on motions, each by its fold; scores of the others, by the
    shipped weights). A render is matched to its motion by name (``motion_normal_12.db3``)."""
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
    ap.add_argument("--hesitant", type=Path, nargs="*", default=[HESITANT],
                    help="the hesitant motions the second set of models trains on too (none: no second set)")
    args = ap.parse_args()
    render_sets = [(d, find_recordings([d])) for d in args.renders]  # a bad directory fails before the training
    data = split([args.dataset], SHIPPED.hold_out, SHIPPED.folds, args.hesitant)
    print(f"training the {SHIPPED.folds} folds on {len(data.train)} motions ({len(data.hesitant)} hesitant)", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        folds, _ = cross_validation(data, SHIPPED, Path(tmp), tracked_renders(data))
        for directory, recordings in render_sets:
            trained, held = scores_by_fold(recordings, folds)
            for label, s in (("trained-on, by fold", trained), ("held out, shipped", held), ("all", trained + held)):
                print(f"{directory} {label} ({len(s)} renders): {headline(s) if s else '-'}", flush=True)


if __name__ == "__main__":
    main()
