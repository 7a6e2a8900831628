"""The ``extended`` predictor: causal, exact on minimum-jerk static reaches, robust to tracking
snaps and dropped frames, never worse than the paper's method in the paper's own setting."""

import numpy as np
import pytest

from otpviz.evaluation.runner import evaluate
from otpviz.evaluation.synthetic import StaticHandoverParams, static_handover, static_handover_set
from otpviz.prediction.configs import CONFIGS, make_predictor, resolve_configs
from otpviz.types import Event, Phase

EXT = CONFIGS["extended"]
#: ``learned`` is ``extended`` with another walking prior: what holds for one holds for both
BOTH = pytest.mark.parametrize("cfg", ["extended", "learned"])


def run(motion, hand=None, t=None, cfg="extended"):
    pred = make_predictor(CONFIGS[cfg], motion.robot_position, motion.human_position)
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


@BOTH
def test_causal(cfg):
    m = static_handover_set(1, seed=5)[0]
    full = run(m, cfg=cfg)
    k = len(m.t) // 2
    other = m.hand.copy()
    other[k:] += [0.3, -0.2, 0.1]  # a different future
    prefix = run(m, hand=other, cfg=cfg)
    for a, b in zip(full[:k], prefix[:k]):
        assert a.phase == b.phase and a.t0 == b.t0 and a.tf == b.tf
        if a.integrated is None:
            assert b.integrated is None
        else:
            np.testing.assert_array_equal(a.integrated, b.integrated)


@BOTH
def test_robust_to_a_tracking_snap(cfg):
    m = exact_reach()
    hand = m.hand.copy()
    k = int(np.searchsorted(m.t, m.meta["reach_onset_time"] + 0.3))
    hand[k : k + 2] += [0.0, 0.5, 0.0]  # the keypoint snaps 0.5 m away for 2 frames
    snapped = run(m, hand=hand, cfg=cfg)
    assert np.linalg.norm(final(snapped) - m.reference_otp) < 0.02
    assert max(np.linalg.norm(s.integrated - m.reference_otp) for s in snapped if s.integrated is not None) < 0.35


@BOTH
def test_robust_to_a_dropped_frame(cfg):
    m = exact_reach()
    keep = np.ones(len(m.t), bool)
    keep[int(np.searchsorted(m.t, m.meta["reach_onset_time"] + 0.4))] = False
    steps = run(m, hand=m.hand[keep], t=m.t[keep], cfg=cfg)
    assert np.linalg.norm(final(steps) - m.reference_otp) < 0.015


@BOTH
def test_bad_observations_raise(cfg):
    m = exact_reach()
    pred = make_predictor(CONFIGS[cfg], m.robot_position, m.human_position)
    pred.update(0.0, m.hand[0], m.chest[0])
    with pytest.raises(ValueError, match="finite"):
        pred.update(0.1, [np.nan, 0, 0])
    with pytest.raises(ValueError, match="increase"):
        pred.update(0.0, m.hand[0])


@BOTH
def test_at_least_as_good_as_the_paper_in_the_papers_setting(cfg):
    """Standing people, minimum-jerk-like reaches of 1.24 +- 0.28 s: every figure of the eval."""
    result = evaluate(static_handover_set(80, seed=21), resolve_configs([cfg, "paper"])).to_json()["configs"]

    def flat(d, pre=""):
        out = {}
        for k, v in d.items():
            out.update(flat(v, f"{pre}{k}.") if isinstance(v, dict) else {pre + k: v})
        return out

    ext, paper = flat(result[cfg]), flat(result["paper"])
    for key, value in ext.items():
        # of the end's timing, only ends on time are better higher (the rest are early, late, never)
        if value is None or paper[key] is None or (key.startswith("end_timing.") and key != "end_timing.on_time"):
            continue
        if "median" in key:  # errors and convergence fractions: lower is better
            assert value <= paper[key] + 2e-3, key
        else:
            assert value >= paper[key] - 1e-9, key


def walking_take(stop_at_s=1.9, fps=30.0):
    """A person walking at 0.8 m/s towards and past the robot, reaching on the fly: the hand
    rides with the chest, reaches in 0.5 s (minimum jerk) to a point 0.9 m from the robot and
    stays there (the object is taken) while the body walks on."""
    from otpviz.evaluation.datasets import Motion
    from otpviz.prediction.minjerk import minjerk_position

    t = np.arange(0.0, 2.6, 1.0 / fps)
    robot = np.array([0.0, 0.0, 1.13])
    chest = np.column_stack([np.full_like(t, 0.35), 2.8 - 0.8 * t, np.full_like(t, 1.25)])
    hand = chest + [0.15, -0.15, -0.3]
    otp = np.array([0.25, 0.85, 1.15])
    start = stop_at_s - 0.5
    k0 = int(np.searchsorted(t, start))
    for k in range(k0, len(t)):
        hand[k] = minjerk_position(min(t[k], stop_at_s), t[k0], stop_at_s, hand[k0], otp)
    return Motion("walking", t, hand, robot, chest[0], otp, stop_at_s, chest=chest)


@BOTH
def test_a_walking_take_ends_where_the_hand_stops(cfg):
    m = walking_take()
    steps = run(m, cfg=cfg)
    ended = next(k for k, s in enumerate(steps) if s.phase is Phase.ENDED)
    assert abs(m.t[ended] - m.transfer_time) <= 0.1  # within 3 frames of the stop
    assert np.linalg.norm(steps[-1].integrated - m.reference_otp) < 0.03
    # walking: the prediction is the prior until the end, the reach model is not mixed in
    assert all(s.weight == 0.0 for s in steps if s.phase is not Phase.IDLE)


@BOTH
def test_a_body_track_lost_for_a_while_holds_the_last_chest(cfg):
    """The chest lost for 0.4 s of a walker's approach (the torso cut by the image's edge, no
    person found): the prediction carries on from the last chest seen (extended's linear prior
    drifts by up to 0.18 m as the walker moves on 0.32 m from it) and ends where the hand stops,
    as with the chest all along. It never falls back on the start position, 0.8 m behind (0.7 m
    off until this release)."""
    m = walking_take()
    lost = (m.t >= 1.1) & (m.t < 1.5)
    pred = make_predictor(CONFIGS[cfg], m.robot_position, m.human_position)
    steps = [pred.update(float(t), m.hand[k], None if lost[k] else m.chest[k]) for k, t in enumerate(m.t)]
    clean = run(m, cfg=cfg)
    during = [np.linalg.norm(s.integrated - c.integrated) for s, c, gone in zip(steps, clean, lost) if gone and s.integrated is not None]
    assert during and max(during) < 0.2
    assert np.linalg.norm(final(steps) - m.reference_otp) < 0.03
    assert all(s.weight == 0.0 for s in steps if s.phase is not Phase.IDLE)  # walking throughout


def test_walking_prior_has_the_provenance_it_claims(dev_set):
    """WALKING_WEIGHTS are what scripts/fit_extended.py fits on dev motions 0-249."""
    from otpviz.evaluation.datasets import find_motion_files, load_motion
    from otpviz.prediction.extended import WALKING_WEIGHTS
    from otpviz.training.linear_prior import fit_linear_prior as fit

    motions = [load_motion(f) for f in find_motion_files([dev_set])]
    dev = [m for m in motions if m.valid and int(m.name.rsplit("_", 1)[1]) < 250]
    np.testing.assert_allclose(fit(dev, EXT), WALKING_WEIGHTS, atol=1e-4)


def test_beats_the_paper_on_held_out_real_handovers(dev_set):
    """Motions 250-299 were not used to fit anything: there ``extended`` must still be at least as
    good as the paper's method on every box figure, and far better before the transfer."""
    from otpviz.evaluation.datasets import find_motion_files, load_motion
    from otpviz.evaluation.metrics import summarize

    motions = [load_motion(f) for f in find_motion_files([dev_set])]
    held = [m for m in motions if int(m.name.rsplit("_", 1)[1]) >= 250]
    result = evaluate(held, resolve_configs(["extended", "paper"]))
    ext, paper = (summarize(result.scores[c]) for c in ("extended", "paper"))
    for axis in ("x", "y", "z", "all"):
        assert ext["coarse_box"][axis] >= paper["coarse_box"][axis] - 1e-9
    assert ext["end_10cm"] >= paper["end_10cm"] + 0.2
    for lead in ("0.2", "0.5"):
        assert ext["lead"][lead]["in_15cm"] >= paper["lead"][lead]["in_15cm"] + 0.2


def walk_stop_reach():
    """The paper's setting with a tracked chest: a person walks up (about 1 m/s), stops, waits,
    then reaches (scenario ``normal``: hand and chest of the rendered skeleton)."""
    from otpviz.evaluation.datasets import Motion
    from otpviz.sources import body as B
    from otpviz.sources.synthetic import hand_center

    sc = B.SCENARIOS["normal"]
    t, joints, _ = B.scenario_skeletons(sc, 30.0)
    hand = np.array([hand_center(j) for j in joints])
    k = int(np.searchsorted(t, sc.transfer_s - 1e-6))
    robot = np.array([0.0, 0.0, 1.1])
    return sc, Motion("walk_stop_reach", t, hand, robot, joints[0, B.CHEST], hand[k], sc.transfer_s, chest=joints[:, B.CHEST])


def test_a_walker_is_walking_and_a_person_who_stops_to_reach_is_standing():
    """The walker/stander decision on both kinds of motion: on the fly, the walking prior and
    no reach model; walk, stop and reach, the reach model from the reach's onset after the stop
    (not the walking prior, and no end while slowing down to stop)."""
    walker = walking_take()
    steps = run(walker)
    assert all(s.ts is None for s in steps)  # never the standing person's reach model
    assert steps[-1].phase is Phase.ENDED
    sc, stander = walk_stop_reach()
    steps = run(stander)
    onset = next(s.ts for s in steps if s.ts is not None)
    assert sc.walk_s < onset < sc.reach_start_s + 0.3  # the reach model takes over at the reach, after the stop
    ends = [s.t for s in steps if s.phase is Phase.ENDED]
    assert ends and ends[0] > sc.reach_start_s + 0.5  # not ended while slowing down to stop
    assert np.linalg.norm(final(steps) - stander.reference_otp) < 0.10


def test_an_arm_swinging_as_a_person_walks_past_far_away_is_no_reach():
    """A person walking across 2.4 m from the robot (not towards it) swings the arm forwards as
    fast as a reach. The reach model took that for a reach and ended the prediction there, long
    before the person came near (a dev render: 0.2 s after the start, 3 s before the transfer)."""
    from otpviz.evaluation.datasets import Motion

    t = np.arange(0.0, 1.5, 1.0 / 30.0)
    robot = np.array([0.0, 0.0, 1.13])
    chest = np.column_stack([-0.6 + 0.8 * t, np.full_like(t, 2.4), np.full_like(t, 1.25)])
    swing = 0.2 * np.sin(2 * np.pi * t / 1.0)  # +-0.2 m along y, up to 1.3 m/s towards the robot
    hand = chest + np.column_stack([np.full_like(t, 0.15), swing, np.full_like(t, -0.3)])
    m = Motion("walk_past", t, hand, robot, chest[0], np.array([0.0, 1.2, 1.1]), 5.0, chest=chest)
    steps = run(m)
    assert all(s.phase is Phase.IDLE and s.ts is None for s in steps)


def _hesitant_motion():
    """A person 1.8 m from the robot reaches out and stops short (the hand ends 1.36 m from the
    robot), takes the hand back, steps in to 1.25 m and reaches again, to hand over 0.75 m out."""
    from otpviz.evaluation.datasets import Motion
    from otpviz.prediction.minjerk import minjerk_progress

    t = np.arange(0.0, 5.0, 1.0 / 30.0)
    robot = np.array([0.0, 0.0, 1.1])
    y = 1.8 - 0.55 * np.array([minjerk_progress(min(max((ti - 2.5) / 0.8, 0.0), 1.0)) for ti in t])
    chest = np.column_stack([np.zeros_like(t), y, np.full_like(t, 1.3)])
    rest, short, full = np.array([0.2, 0.0, -0.35]), np.array([0.15, -0.45, -0.1]), np.array([0.1, -0.5, -0.05])

    def move(a, b, t0, t1):
        return lambda ti: a + (b - a) * minjerk_progress(min(max((ti - t0) / (t1 - t0), 0.0), 1.0))

    phases = [(0.5, move(rest, short, 0.5, 1.1)), (1.3, move(short, rest, 1.3, 1.9)), (3.6, move(rest, full, 3.6, 4.2))]
    rel = np.array([next((f(ti) for t0, f in reversed(phases) if ti >= t0), rest) for ti in t])
    hand = chest + rel
    k = int(np.searchsorted(t, 4.2))
    return Motion("hesitant", t, hand, robot, chest[0], hand[k], float(t[k]), chest=chest)


@BOTH
def test_a_reach_stopped_short_far_from_the_robot_is_abandoned_and_the_next_one_ends_it(cfg):
    """A hesitant person's first reach comes to its end 1.36 m from the robot: no transfer happens
    there, so the prediction goes on (ABANDONED, back to waiting) instead of ending, and the reach
    after stepping in ends it near the reference."""
    m = _hesitant_motion()
    steps = run(m, cfg=cfg)
    abandoned = [s.t for s in steps if Event.ABANDONED in s.events]
    assert abandoned and 0.9 < abandoned[0] < 2.5, abandoned
    ended = [s.t for s in steps if s.phase is Phase.ENDED]
    assert ended and ended[0] > 3.6, ended[:1]
    assert np.linalg.norm(final(steps) - m.reference_otp) < 0.15
    after = next(s for s in steps if s.t > abandoned[0])
    assert after.phase is not Phase.ENDED and after.dynamic is None


def _coming_again(hand_seen_going=True):
    """A person who comes within 1.7 m of the robot, goes back out to 2.6 m and comes again,
    reaching on the fly 1.0 m from the robot at 6.1 s; the hand, 15 cm to their right and 30 cm
    below the chest, is not seen on the way out if ``hand_seen_going`` is False."""
    from otpviz.evaluation.datasets import Motion

    t = np.arange(0.0, 6.5, 1.0 / 30.0)
    robot = np.array([0.0, 0.0, 1.13])
    y = np.interp(t, [0.0, 1.0, 2.0, 3.5, 4.5, 6.5], [2.3, 1.7, 1.7, 2.6, 2.6, 0.6])
    chest = np.column_stack([np.full_like(t, 0.3), y, np.full_like(t, 1.25)])
    hand = chest + [0.15, -0.15, -0.3]
    if not hand_seen_going:
        hand[(t > 2.0) & (t < 4.5)] = np.nan
    k = int(np.searchsorted(t, 6.1))
    return Motion("coming again", t, hand, robot, chest[0], hand[k], float(t[k]), chest=chest)


@BOTH
@pytest.mark.parametrize("hand_seen_going", [True, False])
def test_a_person_who_goes_away_has_the_prediction_withdrawn_and_a_new_one_on_coming_again(cfg, hand_seen_going):
    """The prediction starts within start_distance_m (2 m), is withdrawn (WITHDRAWN, no output)
    once the chest is past withdraw_distance_m (2.2 m) on the way out, whether the hand is seen
    then or not, and starts again (INTENT) within 2 m on the way back: one start and one
    withdrawal each, at the distances they name; the scored prediction is the second one."""
    from otpviz.evaluation.metrics import Trace
    m = _coming_again(hand_seen_going)
    pred = make_predictor(CONFIGS[cfg], m.robot_position, m.human_position)
    seen = np.isfinite(m.hand).all(axis=1)
    steps = [pred.update(float(t), m.hand[k], m.chest[k]) if seen[k] else pred.coast(float(t), m.chest[k])
             for k, t in enumerate(m.t)]
    distance = np.hypot(*(m.chest[:, :2] - m.robot_position[:2]).T)
    starts = [k for k, s in enumerate(steps) if Event.INTENT in s.events]
    withdrawn = [k for k, s in enumerate(steps) if Event.WITHDRAWN in s.events]
    assert len(starts) == 2 and len(withdrawn) == 1, (starts, withdrawn)
    assert starts[0] < withdrawn[0] < starts[1]
    assert distance[starts[0]] < 2.0 <= distance[starts[0] - 1] and distance[starts[1]] < 2.0 <= distance[starts[1] - 1]
    assert distance[withdrawn[0]] > 2.2 >= distance[withdrawn[0] - 1]
    assert all(s.integrated is None and s.phase is Phase.IDLE for s in steps[withdrawn[0]:starts[1]])
    trace = Trace.from_steps(steps)
    assert trace.first == starts[1] and trace.restarts == 1


@BOTH
@pytest.mark.parametrize("hand_seen_going", [True, False])
def test_a_person_who_walks_away_after_a_reach_ended_has_it_withdrawn_and_a_new_one_on_coming_again(cfg, hand_seen_going):
    """An exact minimum-jerk reach ends (END_TIME) at its stop; the person then walks back out to
    2.6 m and comes again. The ended prediction is held until the chest is past 2.2 m, withdrawn
    there (the hand seen on the way out or not), and a new one starts within 2 m. Ended, the
    prediction used to be held for good: a hesitant person who stopped short and came again was
    scored on the first stop."""
    m = exact_reach(duration_s=1.24)
    t_out = np.arange(m.t[-1] + 1.0 / 30.0, m.t[-1] + 6.0, 1.0 / 30.0)
    y = np.interp(t_out, t_out[0] + np.array([0.0, 0.5, 2.0, 3.0, 5.0]), [1.15, 1.15, 2.6, 2.6, 1.0])
    chest_out = np.column_stack([np.zeros_like(t_out), y, np.full_like(t_out, 1.3)])
    hand_out = chest_out + [0.2, -0.05, -0.35]
    seen_out = np.ones(len(t_out), bool) if hand_seen_going else ~((t_out > t_out[0] + 0.5) & (t_out < t_out[0] + 3.0))
    t, chest = np.concatenate([m.t, t_out]), np.concatenate([m.chest, chest_out])
    hand, seen = np.concatenate([m.hand, hand_out]), np.concatenate([np.ones(len(m.t), bool), seen_out])
    pred = make_predictor(CONFIGS[cfg], m.robot_position, m.human_position)
    steps = [pred.update(float(ti), hand[k], chest[k]) if seen[k] else pred.coast(float(ti), chest[k])
             for k, ti in enumerate(t)]
    events = {e: [k for k, s in enumerate(steps) if e in s.events]
              for e in (Event.END_TIME, Event.WITHDRAWN, Event.INTENT)}
    distance = np.hypot(*(chest[:, :2] - m.robot_position[:2]).T)
    (ended,), (withdrawn,), starts = events[Event.END_TIME], events[Event.WITHDRAWN], events[Event.INTENT]
    assert abs(t[ended] - m.transfer_time) <= 0.1 and ended < len(m.t)
    assert all(s.phase is Phase.ENDED for s in steps[ended:withdrawn])
    assert distance[withdrawn] > 2.2 >= distance[withdrawn - 1]
    assert len(starts) == 2 and starts[1] > withdrawn and distance[starts[1]] < 2.0 <= distance[starts[1] - 1]
    assert all(s.phase is Phase.IDLE and s.integrated is None for s in steps[withdrawn:starts[1]])


@BOTH
def test_a_person_seen_while_the_hand_is_not_is_still_followed(cfg):
    """The hand out of sight while the walker comes on (the predictor coasts, the chest is
    tracked), then the hand seen while the body is lost for a while (the torso cut off by the
    image's edge):
    the prediction starts on the chest seen last, within ``start_distance_m``, and ends where
    the hand stops. Coasting used to drop the chest, so the prediction stayed idle on the chest
    from before the hand went out of sight, 2.7 m out."""
    m = walking_take()
    pred = make_predictor(CONFIGS[cfg], m.robot_position, m.human_position)
    hidden, body_lost = (m.t >= 0.2) & (m.t < 1.3), (m.t >= 1.3) & (m.t < 1.6)
    steps = [pred.coast(float(t), m.chest[k]) if hidden[k] else pred.update(float(t), m.hand[k], None if body_lost[k] else m.chest[k])
             for k, t in enumerate(m.t)]
    first_seen = int(np.argmax(body_lost))
    assert steps[first_seen - 1].phase is Phase.IDLE and steps[first_seen].phase is not Phase.IDLE
    assert np.linalg.norm(final(steps) - m.reference_otp) < 0.05


@BOTH
def test_a_reach_whose_hand_is_lost_after_its_speed_peak_ends_at_its_end_time(cfg):
    """A standing person's reach near the robot whose hand leaves the view after the speed peak
    (it goes out of view beside the robot): t_f is known, so the reach ends then, at its last
    dynamic estimate, instead of holding its blend for good. Lost before the peak, it holds."""
    m = exact_reach()
    pred = make_predictor(CONFIGS[cfg], m.robot_position, m.human_position)
    steps, lost_from = [], None
    for k, t in enumerate(m.t):
        if lost_from is None or t < lost_from:
            steps.append(pred.update(float(t), m.hand[k], m.chest[k]))
            seen = steps[-1]  # the last step with the hand
            if lost_from is None and Event.PEAK in seen.events:
                lost_from = float(t) + 0.05
        else:
            steps.append(pred.coast(float(t), m.chest[k]))
    assert lost_from is not None and steps[-1].phase is Phase.ENDED
    end = next(s for s in steps if s.phase is Phase.ENDED)
    assert Event.END_TIME in end.events and abs(end.t - seen.tf) <= 1 / 30 + 1e-9
    assert np.array_equal(end.integrated, seen.dynamic)
    assert np.linalg.norm(end.integrated - m.reference_otp) < 0.05

    before_peak = make_predictor(CONFIGS[cfg], m.robot_position, m.human_position)
    held = []
    for k, t in enumerate(m.t):
        started = held and held[-1].t0 is not None and held[-1].ts is not None
        held.append(before_peak.coast(float(t), m.chest[k]) if started else before_peak.update(float(t), m.hand[k], m.chest[k]))
    assert held[-1].phase is not Phase.ENDED


@BOTH
def test_a_chest_lost_far_out_is_kept_within_arm_s_reach_of_the_hand(cfg):
    """The body lost 2.6 m out (the torso leaves the view at its side) while the hand, seen, comes
    in: the chest held is kept within ARM_REACH_M of the hand, so the prediction starts (late: the
    chest trails the hand by all of that reach) and ends within 10 cm of where the hand stops.
    Held where it was last seen, it never came within start_distance_m."""
    m = walking_take()
    pred = make_predictor(CONFIGS[cfg], m.robot_position, m.human_position)
    steps = [pred.update(float(t), m.hand[k], m.chest[k] if t < 0.3 else None) for k, t in enumerate(m.t)]
    assert any(s.phase is not Phase.IDLE for s in steps)
    assert np.linalg.norm(final(steps) - m.reference_otp) < 0.10
