"""Refit the walking prior of ``extended`` (``WALKING_WEIGHTS`` in otpviz/prediction/extended.py)
on dev motions 0-249 (250-299 stay held out) and print it, with its 5-fold cross-validated figures.

    .venv/bin/python scripts/fit_extended.py [../shared/datasets/dynamic-handover/dev]
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from otpviz.evaluation.datasets import find_motion_files, load_motion
from otpviz.evaluation.metrics import summarize
from otpviz.evaluation.runner import evaluate
from otpviz.prediction.extended import ExtendedConfig
from otpviz.training.linear_prior import fit_linear_prior

HELD_OUT_FROM = 250


def dev_motions(folder: Path) -> list:
    """The valid dev motions with a chest track and an index below HELD_OUT_FROM."""
    motions = [load_motion(f) for f in find_motion_files([folder])]
    return [m for m in motions if m.valid and m.chest is not None and int(m.name.rsplit("_", 1)[1]) < HELD_OUT_FROM]


def main(folder: Path) -> None:
    dev, cfg, scores = dev_motions(folder), ExtendedConfig(), []
    for fold in range(5):  # cross-validated: fitted without the motions it is scored on
        test = [m for i, m in enumerate(dev) if i % 5 == fold]
        weights = fit_linear_prior([m for i, m in enumerate(dev) if i % 5 != fold], cfg)
        scores += evaluate(test, [replace(cfg, walking_weights=tuple(map(tuple, weights)))]).scores["extended"]
    s = summarize(scores)
    box, lead = s["coarse_box"], s["lead"]
    print(f"5-fold CV on {len(dev)} motions: coarse box x/y/z/all {box['x']:.0%} {box['y']:.0%} {box['z']:.0%} "
          f"{box['all']:.0%}; end 10/15 cm {s['end_10cm']:.0%} {s['end_15cm']:.0%}; convergence into 15 cm "
          f"(median) {s['convergence_15cm_median']:.0%}; lead 0.2 s {lead['0.2']['in_10cm']:.0%} "
          f"{lead['0.2']['in_15cm']:.0%}; lead 0.5 s {lead['0.5']['in_10cm']:.0%} {lead['0.5']['in_15cm']:.0%}")
    print("WALKING_WEIGHTS: tuple = (")
    for row in fit_linear_prior(dev, cfg):
        print("    (" + ", ".join(f"{w:.4f}" for w in row) + "),")
    print(")")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "../shared/datasets/dynamic-handover/dev"))
