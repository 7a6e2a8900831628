"""Behaviour of the paper's predictor: intent, features 1-3, end detection, causality, bad input."""

from dataclasses import replace

import numpy as np
import pytest

from otpviz.evaluation.synthetic import StaticHandoverParams, static_handover
from otpviz.prediction.configs import CONFIGS, UnknownConfigError, resolve_configs
from otpviz.prediction.minjerk import minjerk_position
from otpviz.kinematics import least_squares_velocity
from otpviz.prediction.otp import OTPPredictor, PredictorConfig, static_otp
from otpviz.types import Event, Phase

ROBOT = np.array([0.0, 0.0, 1.1])
HUMAN = np.array([0.0, 1.2, 1.3])


def run(config, motion):
    pred = OTPPredictor(config, motion.robot_position, motion.human_position)
    return [pred.update(t, x) for t, x in zip(motion.t, motion.hand)]


def reach(noise=0.0, seed=0, **kw):
    params = StaticHandoverParams(noise_m=noise, sway_m=0.0, **kw)
    return static_handover("reach", params, seed=seed)


def events(steps):
    return [(s.t, e) for s in steps for e in s.events]


def test_least_squares_velocity_is_exact_on_a_line():
    samples = [(t, 1 + 0.5 * t, -2 * t, 0.1) for t in (0.0, 0.03, 0.07, 0.1, 0.13)]
    np.testing.assert_allclose(least_squares_velocity(samples), [0.5, -2.0, 0.0], atol=1e-12)


def test_dynamic_otp_equals_true_end_point_after_first_frame():
    x0, xf, t0, tf = np.array([0.2, 1.1, 0.95]), np.array([0.05, 0.55, 1.05]), 1.0, 2.24
    pred = OTPPredictor(CONFIGS["fix+lin"], ROBOT, HUMAN)
    pred.start(t0, x0)
    ts = t0 + np.arange(0, 40) / 30
    steps = [pred.update(t, minjerk_position(t, t0, tf, x0, xf)) for t in ts]
    assert steps[0].dynamic is None
    for s in steps[1:]:
        np.testing.assert_allclose(s.dynamic, xf, atol=1e-9)
    assert steps[-1].phase is Phase.ENDED
    np.testing.assert_allclose(steps[-1].integrated, xf, atol=1e-9)


PAPER_NAMES = [n for n in CONFIGS if n not in ("extended", "learned")]


@pytest.mark.parametrize("name", PAPER_NAMES)
def test_integrated_is_weighted_sum_and_weight_follows_eq3(name):
    cfg = CONFIGS[name]
    steps = run(cfg, reach(noise=0.002))
    active = [s for s in steps if s.phase in (Phase.FIXATION, Phase.BLENDING)]
    assert active, "the reach must trigger a prediction"
    for s in active:
        if s.dynamic is None or s.ts is None:
            np.testing.assert_allclose(s.integrated, s.static)
            assert s.weight == 0.0
            continue
        w = min(max((s.t - s.ts) / (s.tf - s.ts), 0.0), 1.0)
        expected = w if cfg.linear_weights else 0.2 * w + 0.8 * w * w
        assert s.weight == pytest.approx(expected, abs=1e-12)
        np.testing.assert_allclose(s.integrated, s.weight * s.dynamic + (1 - s.weight) * s.static, atol=1e-12)


def test_linear_and_quadratic_weights_differ_as_eq3_says():
    m = reach(noise=0.002)
    lin, quad = run(CONFIGS["fix+lin+tf"], m), run(CONFIGS["fix+tf"], m)
    seen = 0
    for a, b in zip(lin, quad):
        assert a.ts == b.ts and a.tf == b.tf  # weights change neither t_s nor t_f
        if a.phase is Phase.BLENDING:
            assert b.weight == pytest.approx(0.2 * a.weight + 0.8 * a.weight**2, abs=1e-12)
            seen += 0 < a.weight < 1
    assert seen > 5


def test_static_otp_is_half_way_between_robot_and_human():
    np.testing.assert_allclose(static_otp(ROBOT, HUMAN), [0.0, 0.6, 1.2])
    m = reach()
    s = next(s for s in run(CONFIGS["fix+lin+tf"], m) if s.phase is not Phase.IDLE)
    np.testing.assert_allclose(s.static, 0.5 * (m.robot_position + m.human_position))


def test_static_otp_uses_the_body_position_at_intent():
    m = reach()
    pred = OTPPredictor(CONFIGS["fix+lin+tf"], m.robot_position, m.human_position)
    body = m.human_position + [0.0, -0.4, 0.0]
    steps = [pred.update(t, x, body) for t, x in zip(m.t, m.hand)]
    s = next(s for s in steps if s.phase is not Phase.IDLE)
    np.testing.assert_allclose(s.static, 0.5 * (m.robot_position + body))


def test_a_body_track_lost_at_intent_keeps_its_last_chest():
    """The body given until 3 frames before the reach starts, then None, and NaN at t_0 (lost
    too): the static OTP is half-way to the last chest given, not to the session's initial human
    position."""
    m = reach()
    pred = OTPPredictor(CONFIGS["fix+lin+tf"], m.robot_position, m.human_position)
    body = m.human_position + [0.1, -0.4, 0.0]
    t0 = next(s.t for s in run(CONFIGS["fix+lin+tf"], m) if s.phase is not Phase.IDLE)
    lost = lambda t: None if t < t0 else np.full(3, np.nan)  # noqa: E731
    steps = [pred.update(t, x, body if t < t0 - 0.1 else lost(t)) for t, x in zip(m.t, m.hand)]
    s = next(s for s in steps if s.phase is not Phase.IDLE)
    assert s.t == t0
    np.testing.assert_allclose(s.static, 0.5 * (m.robot_position + body))


def test_fixation_outputs_static_until_dynamic_enters_interaction_space():
    cfg = CONFIGS["fix+lin"]
    m = reach(noise=0.002)
    pred = OTPPredictor(cfg, m.robot_position, m.human_position)
    steps = [pred.update(t, x) for t, x in zip(m.t, m.hand)]
    started = [s for s in steps if s.phase is not Phase.IDLE]
    before = [s for s in started if s.ts is None]
    assert before, "the dynamic OTP starts outside the interaction space on a fresh reach"
    for s in before:
        assert s.phase is Phase.FIXATION
        np.testing.assert_array_equal(s.integrated, s.static)
        if s.dynamic is not None:
            assert not (np.all(s.dynamic >= pred.space_lo) and np.all(s.dynamic <= pred.space_hi))
    first = next(s for s in started if s.ts is not None)
    assert first.ts == first.t and Event.DYNAMIC_USABLE in first.events
    assert np.all(first.dynamic >= pred.space_lo) and np.all(first.dynamic <= pred.space_hi)
    # without fixation, t_s = t_0 and the output blends from the first step
    nofix = run(CONFIGS["lin"], m)
    s0 = next(s for s in nofix if s.phase is not Phase.IDLE)
    assert s0.ts == s0.t0 and s0.phase is Phase.BLENDING


def test_end_time_update_at_detected_peak():
    # a fast reach (peak about 2 m/s) so the 1.5 m/s peak threshold is crossed
    m = reach(noise=0.001, duration_s=0.6, otp_m=(0.0, 0.35, 1.1))
    steps = run(CONFIGS["fix+lin+tf"], m)
    peak = [s for s in steps if Event.PEAK in s.events]
    assert len(peak) == 1
    p = peak[0]
    assert p.tf == pytest.approx(p.t + (p.t - p.t0), abs=1e-12)
    before = steps[steps.index(p) - 1]
    assert before.tf == pytest.approx(p.t0 + 1.24)
    # the peak is reported after the speed maximum, once speed fell below 80 % of it
    speeds = [s.speed_mps for s in steps[: steps.index(p) + 1]]
    assert max(speeds) > 1.5 and p.speed_mps < 0.8 * max(speeds)
    # without Feature 3, t_f never moves
    fixed = run(CONFIGS["fix+lin"], m)
    assert {s.tf for s in fixed if s.tf is not None} == {fixed[-1].t0 + 1.24}


def test_intent_detected_during_the_reach_not_while_standing():
    m = reach(noise=0.003, seed=3, wait_s=1.0)
    steps = run(CONFIGS["fix+lin+tf"], m)
    intent = [t for t, e in events(steps) if e is Event.INTENT]
    assert len(intent) == 1
    assert 1.0 < intent[0] < 1.0 + 0.6  # inside the first half of the 1.24 s reach
    assert all(s.phase is Phase.IDLE for s in steps if s.t < 1.0)


def test_no_intent_for_noise_or_sideways_motion():
    t = np.arange(0, 3, 1 / 30)
    rng = np.random.default_rng(0)
    still = np.array([0.2, 1.0, 1.0]) + rng.normal(0, 0.004, (len(t), 3))
    sideways = np.array([0.2, 1.0, 1.0]) + np.outer(np.sin(2 * t), [0.5, 0.05, 0.0])
    for hand in (still, sideways):
        pred = OTPPredictor(CONFIGS["fix+lin+tf"], ROBOT, HUMAN)
        assert all(pred.update(ti, x).phase is Phase.IDLE for ti, x in zip(t, hand))


def test_prediction_ends_when_hand_moves_away_and_stays_frozen():
    t = np.arange(0, 3, 1 / 30)
    y = np.where(t < 1.0, 1.0 - 0.7 * t, 0.3 + 0.7 * (t - 1.0))  # towards, then back at 0.7 m/s
    hand = np.column_stack([np.full_like(t, 0.1), y, np.full_like(t, 1.1)])
    pred = OTPPredictor(CONFIGS["fix+lin"], ROBOT, HUMAN)
    steps = [pred.update(ti, x) for ti, x in zip(t, hand)]
    ends = [(ti, e) for ti, e in events(steps) if e in (Event.END_AWAY, Event.END_TIME)]
    assert len(ends) == 1 and ends[0][1] is Event.END_AWAY
    t_end = ends[0][0]
    assert 1.0 < t_end < 1.5  # 10 cm back takes 0.14 s; the 3-frame rule adds a little
    last = next(s for s in steps if s.t == t_end)
    for s in steps:
        if s.t > t_end:
            assert s.phase is Phase.ENDED
            np.testing.assert_array_equal(s.integrated, last.integrated)


def test_prediction_ends_at_tf():
    steps = run(CONFIGS["fix+lin"], reach(noise=0.001))
    end = [s for s in steps if Event.END_TIME in s.events]
    assert len(end) == 1 and end[0].t >= end[0].tf
    assert steps[steps.index(end[0]) - 1].t < end[0].tf


def test_arm_swing_sign_changes_do_not_end_prediction():
    m = reach(noise=0.002)
    hand = m.hand.copy()
    k = int(np.searchsorted(m.t, 1.3))
    hand[k : k + 2, 1] += 0.02  # a 2 cm jitter back: sign change, not 10 cm away
    pred = OTPPredictor(CONFIGS["fix+lin"], m.robot_position, m.human_position)
    steps = [pred.update(t, x) for t, x in zip(m.t, hand)]
    assert not any(e is Event.END_AWAY for _, e in events(steps))


@pytest.mark.parametrize("name", PAPER_NAMES)
def test_causal(name):
    m = reach(noise=0.003, seed=5)
    full = run(CONFIGS[name], m)
    k = len(m.t) // 2
    pred = OTPPredictor(CONFIGS[name], m.robot_position, m.human_position)
    hand = m.hand.copy()
    hand[k:] += 0.5  # a different future
    prefix = [pred.update(t, x) for t, x in zip(m.t, hand)][:k]
    for a, b in zip(full[:k], prefix):
        assert a.phase == b.phase and a.tf == b.tf and a.ts == b.ts
        if a.integrated is None:
            assert b.integrated is None
        else:
            np.testing.assert_array_equal(a.integrated, b.integrated)


def test_bad_observations_raise_clear_errors():
    pred = OTPPredictor(CONFIGS["fix+lin+tf"], ROBOT, HUMAN)
    pred.update(0.0, [0, 1, 1])
    with pytest.raises(ValueError, match="finite"):
        pred.update(0.1, [np.nan, 1, 1])
    with pytest.raises(ValueError, match="increase"):
        pred.update(0.0, [0, 1, 1])
    with pytest.raises(ValueError, match="finite"):
        OTPPredictor(CONFIGS["fix+lin+tf"], [0, 0], HUMAN)


@pytest.mark.parametrize(
    "field, value",
    [("default_duration_s", 0.0), ("velocity_window_s", 0.0), ("peak_drop_ratio", 1.5), ("intent_speed_mps", -1.0)],
)
def test_absurd_parameters_are_rejected(field, value):
    with pytest.raises(ValueError, match=field):
        replace(PredictorConfig(), **{field: value})


def test_eight_named_configs_and_alias():
    assert list(CONFIGS) == ["fix+lin+tf", "fix+lin", "fix+tf", "fix", "lin+tf", "lin", "tf", "base", "extended", "learned"]
    paper_eight = [c for c in CONFIGS.values() if isinstance(c, PredictorConfig)]
    flags = {(c.initial_fixation, c.linear_weights, c.end_time_update) for c in paper_eight}
    assert len(paper_eight) == 8 and len(flags) == 8
    paper = resolve_configs(["paper"])[0]
    assert paper.name == "paper" and replace(paper, name="fix+lin+tf") == CONFIGS["fix+lin+tf"]
    assert [c.name for c in resolve_configs(["all"])] == list(CONFIGS)
    with pytest.raises(UnknownConfigError, match="unknown config"):
        resolve_configs(["nope"])


def test_a_config_named_twice_runs_once():
    assert [c.name for c in resolve_configs(["all", "paper"])] == list(CONFIGS)
    assert [c.name for c in resolve_configs(["paper", "all"])] == ["paper", *list(CONFIGS)[1:]]


def test_config_overrides_are_named_like_that_and_checked():
    (cfg,) = resolve_configs(["paper:peak_drop_ratio=0.7,intent_s=0.1"])
    assert cfg.name == "paper:peak_drop_ratio=0.7,intent_s=0.1"
    assert (cfg.peak_drop_ratio, cfg.intent_s, cfg.initial_fixation) == (0.7, 0.1, True)
    (ext,) = resolve_configs(["extended:end_fast_mps=1.0"])
    assert ext.end_fast_mps == 1.0 and ext.walking_weights == CONFIGS["extended"].walking_weights
    assert resolve_configs(["fix+lin+tf:interaction_margin_m=0.4/0.1/0.3"])[0].interaction_margin_m == (0.4, 0.1, 0.3)
    # each refusal says what is allowed
    for bad, message in (("paper:nope=1", "not a field"), ("paper:peak_drop_ratio=2", r"peak_drop_ratio=2 must be in \(0, 1\)"),
                         ("paper:peak_drop_ratio=abc", "not a finite number"), ("paper:walking_weights=1", "not a field"),
                         ("paper:linear_weights=maybe", "not true or false"), ("paper:intent_s=nan", "not a finite number"),
                         ("all:intent_s=0.1", r"'all' takes no overrides.*-c paper:intent_s=0.1"),
                         ("paper:peak_drop_ratio", r"'peak_drop_ratio' needs a value \(paper:peak_drop_ratio=VALUE; now 0.8\)"),
                         ("paper:interaction_margin_m=0.4/0.1", "takes 3 finite numbers separated by /"),
                         ("paper:interaction_margin_m=0.4/0.1/9", r"each in \[0, 5\] m"),
                         ("extended:end_closing_mps=3", r"end_closing_mps=3 must be in \[0, end_fast_mps\)"),
                         ("extended:onset_frames=0", "onset_frames=0 must be in 1..100"),
                         ("learned:withdraw_distance_m=1.5", r"withdraw_distance_m=1.5 must be in \(start_distance_m = 2, 100\] m"),
                         ("extended:start_distance_m=2.5", r"withdraw_distance_m=2.2 must be in \(start_distance_m = 2.5, 100\] m")):
        with pytest.raises(UnknownConfigError, match=message):
            resolve_configs([bad])


def test_a_session_holds_a_predictors_last_step_on_an_observation_it_refuses():
    """A frame whose time does not follow the last one's (a tracker that repeats a frame): every
    predictor's step for it is its last step stamped with that frame's time, without the events,
    so a viewer does not announce the intent twice."""
    from otpviz.session import Session
    from otpviz.types import HandObservation, TrackStatus

    class Repeater:  # a tracker whose observations are given
        mount = None

        def __init__(self, observations):
            self.observations = list(observations)

        def process(self, frame, body=None):
            return [self.observations.pop(0)]

    chest = np.array([0.0, 1.2, 1.2])  # robot frame, within start_distance_m of the default robot

    def obs(t, k):
        return HandObservation(t=t, frame_number=k, status=TrackStatus.TRACKING, position_robot=chest + [0.1, -0.3, -0.2],
                               body_robot=chest)

    session = Session(Repeater([obs(0.0, 0), obs(0.0, 1), obs(1 / 30, 2)]), [CONFIGS["extended"], PredictorConfig()], None)
    first, repeated, after = (session.process(None)[0] for _ in range(3))
    assert Event.INTENT in first.steps["extended"].events
    for name, step in repeated.steps.items():
        assert step.t == 0.0 and step.events == () and step.phase is first.steps[name].phase
    np.testing.assert_array_equal(repeated.steps["extended"].integrated, first.steps["extended"].integrated)
    assert after.steps["extended"].t == 1 / 30 and list(after.steps) == ["extended", "paper"]
