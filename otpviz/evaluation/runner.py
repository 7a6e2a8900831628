"""Run predictor configurations over motions and collect the protocol's figures."""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from otpviz.evaluation.datasets import Motion
from otpviz.evaluation.metrics import MotionScore, Trace, motion_record, score_motion, summarize
from otpviz.prediction.configs import make_predictor, trained_motions
from otpviz.prediction.otp import PredictorConfig
from otpviz.types import PredictionStep


def predict_motion(motion: Motion, config: PredictorConfig) -> list[PredictionStep]:
    """Feed a motion's hand trajectory (and chest, for predictors that use it) frame by frame; a
    frame whose hand is NaN (lost by a tracker) is one the predictor coasts through."""
    predictor = make_predictor(config, motion.robot_position, motion.human_position)
    chest = motion.chest
    seen = np.isfinite(motion.hand).all(axis=1)
    return [
        predictor.update(float(t), motion.hand[k], None if chest is None else chest[k]) if seen[k]
        else predictor.coast(float(t), None if chest is None else chest[k])
        for k, t in enumerate(motion.t)
    ]


@dataclass
class EvalResult:
    """Scores of every configuration on every valid motion."""

    configs: list[str]
    scores: dict[str, list[MotionScore]]
    skipped: dict[str, str]  # the motions (or recordings) marked invalid: name -> why
    tracking: dict | None = None  # end-to-end runs with ground truth: the tracker's figures
    #: end-to-end runs with ground truth at every frame: recordings.TRUTH_REPLAYS name -> config
    #: -> the scores with the truth in place of a tracker's output (in the order of ``scores``)
    truth_replays: dict[str, dict[str, list[MotionScore]]] = field(default_factory=dict)
    failures: list = field(default_factory=list)  # items that could not be scored: parallel.Failure
    #: config -> the names of the motions it was fitted on, where any (see ``trained_on``)
    fitted: dict[str, frozenset[str]] = field(default_factory=dict)
    #: folder name -> the names of its motions (or recordings), for a run over two folders or more:
    #: walk-by and hesitant motions (dev, dev-variation) are reported apart as well as together
    groups: dict[str, list[str]] = field(default_factory=dict)

    @property
    def trained_on(self) -> dict[str, int]:
        """Config -> how many of the scored motions (by name) it was fitted on, where any: on
        those its figures are optimistic."""
        return {c: n for c, seen in self.fitted.items() if (n := sum(s.name in seen for s in self.scores[c]))}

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
            "skipped": self.skipped,
            "configs": {name: summarize(self.scores[name]) for name in self.configs},
            "motions": [motion_record(s) for name in self.configs for s in self.scores[name]],
        }
        if self.tracking is not None:
            out["tracking"] = self.tracking
        if trained_on := self.trained_on:
            out["trained_on"] = trained_on
        if self.truth_replays:
            out["truth_replays"] = {name: {c: summarize(s) for c, s in per.items()} for name, per in self.truth_replays.items()}
        if self.groups:
            out["by_folder"] = {folder: {"n_motions": g.n_motions, "configs": {c: summarize(g.scores[c]) for c in g.configs}}
                                for folder, g in self.by_folder().items()}
        return out

    def by_folder(self) -> dict[str, EvalResult]:
        """Each group's scores as a result of its own (the pooled figures stay in this one)."""
        out = {}
        for folder, names in self.groups.items():
            members = set(names)
            out[folder] = EvalResult(configs=self.configs, skipped={n: w for n, w in self.skipped.items() if n in members},
                                     scores={c: [m for m in s if m.name in members] for c, s in self.scores.items()},
                                     fitted=self.fitted)
        return out


@dataclass(frozen=True)
class Skipped:
    """An item its sidecar marks invalid (``"valid": false``), and why (its ``hard_failures``)."""

    reason: str

    @classmethod
    def of(cls, meta: dict) -> Skipped:
        return cls(", ".join(meta.get("hard_failures", [])) or "marked invalid")


def score_one(motion: Motion, configs: list) -> dict[str, MotionScore] | Skipped:
    """Every configuration's score on one motion, or Skipped for one marked invalid. One task of
    a batch: a plain function of its inputs, so that any worker gives the same result."""
    if not motion.valid:
        return Skipped.of(motion.meta)
    return {
        cfg.name: score_motion(motion.name, cfg.name, Trace.from_steps(predict_motion(motion, cfg)),
                               motion.reference_otp, motion.transfer_time, motion.hand)
        for cfg in configs
    }


def collect(names: list[str], configs: list, per_item: list, failures=()) -> EvalResult:
    """An EvalResult from :func:`score_one`'s results, in the items' order (``failures`` index
    the items that could not be scored)."""
    scores: dict[str, list[MotionScore]] = {c.name: [] for c in configs}
    skipped, failed = {}, {f.index for f in failures}
    for k, (name, result) in enumerate(zip(names, per_item)):
        if k in failed:
            continue
        if isinstance(result, Skipped):
            skipped[name] = result.reason
            continue
        for c in configs:
            scores[c.name].append(result[c.name])
    fitted = {c.name: seen for c in configs if (seen := trained_motions(c))}
    return EvalResult(configs=[c.name for c in configs], scores=scores, skipped=skipped, failures=list(failures),
                      fitted=fitted)


#: motion files go to workers in chunks of this many: one takes some 15 ms with every
#: configuration, a Dask task some 3 ms of overhead
MOTIONS_PER_TASK = 25


def _score_chunk(motions: list[Motion], configs: list) -> list:
    return [score_one(m, configs) for m in motions]


def evaluate(
    motions: list[Motion],
    configs: list[PredictorConfig],
    on_motion: Callable[[Motion], None] | None = None,
    workers: int = 1,
    scheduler: str | None = None,
) -> EvalResult:
    """Score each config on each valid motion; invalid motions are skipped and named. Fanned out
    on ``workers`` local processes or a Dask ``scheduler``, in chunks of MOTIONS_PER_TASK."""
    from otpviz.evaluation.parallel import Failure, fan_out

    motions = list(motions)
    n = MOTIONS_PER_TASK
    chunks = [motions[k : k + n] for k in range(0, len(motions), n)]

    def done(k: int) -> None:
        for m in chunks[k] if on_motion is not None else ():
            on_motion(m)

    per_chunk, failed = fan_out(functools.partial(_score_chunk, configs=configs), chunks,
                                [f"{c[0].name}..{c[-1].name}" for c in chunks], workers, scheduler, on_done=done)
    per_item = [r for chunk, result in zip(chunks, per_chunk) for r in (result or [None] * len(chunk))]
    # a chunk that failed: each of its motions did
    failures = [Failure(f.index * n + j, m.name, f.message) for f in failed for j, m in enumerate(chunks[f.index])]
    return collect([m.name for m in motions], configs, per_item, failures)
