"""Run predictor configurations over motions and collect the protocol's figures."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

from otpviz.evaluation.datasets import Motion
from otpviz.evaluation.metrics import MotionScore, Trace, motion_record, score_motion, summarize
from otpviz.prediction.configs import make_predictor
from otpviz.prediction.otp import PredictorConfig
from otpviz.types import PredictionStep


def predict_motion(motion: Motion, config: PredictorConfig) -> list[PredictionStep]:
    """Feed a motion's hand trajectory (and chest, for predictors that use it) frame by frame."""
    predictor = make_predictor(config, motion.robot_position, motion.human_position)
    chest = motion.chest
    return [
        predictor.update(float(t), motion.hand[k], None if chest is None else chest[k])
        for k, t in enumerate(motion.t)
    ]


@dataclass
class EvalResult:
    """Scores of every configuration on every valid motion."""

    configs: list[str]
    scores: dict[str, list[MotionScore]]
    skipped: list[str]  # the motions (or recordings) marked invalid, by name
    tracking: dict | None = None  # end-to-end runs with ground truth: the tracker's figures

    @property
    def n_skipped(self) -> int:
        return len(self.skipped)

    @property
    def n_motions(self) -> int:
        return len(next(iter(self.scores.values()))) if self.scores else 0

    def to_json(self) -> dict:
        out = {
            "n_motions": self.n_motions,
            "n_skipped": self.n_skipped,
            "configs": {name: summarize(self.scores[name]) for name in self.configs},
            "motions": [motion_record(s) for name in self.configs for s in self.scores[name]],
        }
        if self.tracking is not None:
            out["tracking"] = self.tracking
        return out


def evaluate(
    motions: Iterable[Motion],
    configs: list[PredictorConfig],
    on_motion: Callable[[Motion], None] | None = None,
) -> EvalResult:
    """Score each config on each valid motion; invalid motions are skipped and counted."""
    scores: dict[str, list[MotionScore]] = {c.name: [] for c in configs}
    skipped: list[str] = []
    for motion in motions:
        if motion.valid:
            for cfg in configs:
                trace = Trace.from_steps(predict_motion(motion, cfg))
                scores[cfg.name].append(
                    score_motion(motion.name, cfg.name, trace, motion.reference_otp, motion.transfer_time)
                )
        else:
            skipped.append(motion.name)
        if on_motion is not None:
            on_motion(motion)
    return EvalResult(configs=[c.name for c in configs], scores=scores, skipped=skipped)
