"""The ``extended`` predictor: causal, exact on minimum-jerk static reaches, robust to tracking
snaps and dropped frames, never worse than the paper's method in the paper's own setting."""

import numpy as np
import pytest

from otpviz.evaluation.runner import evaluate
from otpviz.evaluation.synthetic import StaticHandoverParams, static_handover, static_handover_set
from otpviz.prediction.configs import CONFIGS, make_predictor, resolve_configs
from otpviz.types import Phase

EXT = CONFIGS["extended"]


def run(motion, hand=None, t=None):
    pred = make_predictor(EXT, motion.robot_position, motion.human_position)
    hand = motion.hand if hand is None else hand
    t = motion.t if t is None else t
    idx = [int(np.argmin(np.abs(motion.t - ti))) for ti in t]
    return [pred.update(ti, hand[k], motion.chest[i]) for k, (ti, i) in enumerate(zip(t, idx))]


def exact_reach(**kw):
    return static_handover("exact", StaticHandoverParams(noise_m=0.0, sway_m=0.0, **kw), seed=0)


def final(steps):
    assert steps[-1].phase is Phase.ENDED
    return steps[-1].integrated


@pytest.mark.parametrize("duration", [0.8, 1.24, 1.6])
def test_converges_to_the_true_end_point_of_a_minimum_jerk_reach(duration):
    m = exact_reach(duration_s=duration)
    steps = run(m)
    assert np.linalg.norm(final(steps) - m.reference_otp) < 0.01
    # and it is there before the transfer, not only at the end
    k = int(np.searchsorted(m.t, m.transfer_time - 0.1))
    assert np.linalg.norm(steps[k].integrated - m.reference_otp) < 0.1


def test_causal():
    m = static_handover_set(1, seed=5)[0]
    full = run(m)
    k = len(m.t) // 2
    other = m.hand.copy()
    other[k:] += [0.3, -0.2, 0.1]  # a different future
    prefix = run(m, hand=other)
    for a, b in zip(full[:k], prefix[:k]):
        assert a.phase == b.phase and a.t0 == b.t0 and a.tf == b.tf
        if a.integrated is None:
            assert b.integrated is None
        else:
            np.testing.assert_array_equal(a.integrated, b.integrated)


def test_robust_to_a_tracking_snap():
    m = exact_reach()
    hand = m.hand.copy()
    k = int(np.searchsorted(m.t, m.meta["reach_onset_time"] + 0.3))
    hand[k : k + 2] += [0.0, 0.5, 0.0]  # the keypoint snaps 0.5 m away for 2 frames
    snapped = run(m, hand=hand)
    assert np.linalg.norm(final(snapped) - m.reference_otp) < 0.02
    assert max(np.linalg.norm(s.integrated - m.reference_otp) for s in snapped if s.integrated is not None) < 0.35


def test_robust_to_a_dropped_frame():
    m = exact_reach()
    keep = np.ones(len(m.t), bool)
    keep[int(np.searchsorted(m.t, m.meta["reach_onset_time"] + 0.4))] = False
    steps = run(m, hand=m.hand[keep], t=m.t[keep])
    assert np.linalg.norm(final(steps) - m.reference_otp) < 0.015


def test_bad_observations_raise():
    m = exact_reach()
    pred = make_predictor(EXT, m.robot_position, m.human_position)
    pred.update(0.0, m.hand[0], m.chest[0])
    with pytest.raises(ValueError, match="finite"):
        pred.update(0.1, [np.nan, 0, 0])
    with pytest.raises(ValueError, match="increase"):
        pred.update(0.0, m.hand[0])


def test_at_least_as_good_as_the_paper_in_the_papers_setting():
    """Standing people, minimum-jerk-like reaches of 1.24 +- 0.28 s: every figure of the eval."""
    result = evaluate(static_handover_set(80, seed=21), resolve_configs(["extended", "paper"])).to_json()["configs"]

    def flat(d, pre=""):
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{pre}{k}.") if isinstance(v, dict) else {pre + k: v})
        return out

    ext, paper = flat(result["extended"]), flat(result["paper"])
    for key, value in ext.items():
        if value is None or paper[key] is None:
            continue
        if "median" in key:  # errors and convergence fractions: lower is better
            assert value <= paper[key] + 2e-3, key
        else:
            assert value >= paper[key] - 1e-9, key
