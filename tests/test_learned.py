"""``learned``: its features, its weights file and where the weights came from. (What it shares
with ``extended`` (causal, robust to snaps and dropped frames, the paper's setting) is tested
for both in test_extended.py.)"""

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from otpviz.types import Event, Phase
from otpviz.prediction.configs import CONFIGS, UnknownConfigError, make_predictor, resolve_configs
from otpviz.prediction.learned import (
    WALKING, FEATURE_LAGS_S, FEATURE_NAMES, LEARNED_WEIGHTS, Hesitation, OtpModels, ReachFeatures, Trees, load_mlp, load_spread,
    load_time_to_transfer, load_weights, mean_and_std, provenance,
)


def test_features_of_a_hand_moving_at_constant_velocity_before_a_still_chest():
    """Closed form: hand = h0 + v t, chest fixed: the hand - chest change over a lag L is v L,
    the hand's velocity v, the chest's 0."""
    robot, chest, h0, v = np.array([0.0, 0.0, 1.1]), np.array([0.3, 2.0, 1.3]), np.array([0.4, 1.8, 1.0]), np.array([0.1, -1.2, 0.3])
    feats = ReachFeatures()
    for t in np.arange(0.0, 1.0, 1 / 30):
        feats.add(float(t), h0 + v * t, chest)
    x = dict(zip(FEATURE_NAMES, feats.vector(robot)))
    h = h0 + v * t
    np.testing.assert_allclose([x[f"hand-robot {a}"] for a in "xyz"], h - robot, atol=1e-12)
    np.testing.assert_allclose([x[f"chest-robot {a}"] for a in "xyz"], chest - robot, atol=1e-12)
    np.testing.assert_allclose([x["chest vx"], x["chest vy"]], 0.0, atol=1e-12)
    np.testing.assert_allclose([x[f"hand v{a}"] for a in "xyz"], v, atol=1e-9)
    for lag in FEATURE_LAGS_S:
        # the sample at or before t - lag: the lag rounds down to whole frames
        frames = int(np.floor(lag * 30 + 1e-6))
        np.testing.assert_allclose([x[f"hand-chest change over {lag:.1f} s {a}"] for a in "xyz"], v * frames / 30, atol=1e-9)


@settings(max_examples=300, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 8), st.integers(1, 3)), elements=st.floats(-1e3, 1e3)))
def test_the_ensemble_mean_and_spread_are_numpys_to_the_bit(members):
    """The faster mean and std of the members are np.mean's and np.std's, bit for bit: the shipped
    figures and the spread model were computed with those."""
    mean, std = mean_and_std(members)
    np.testing.assert_array_equal(mean, members.mean(axis=0))
    np.testing.assert_array_equal(std, members.std(axis=0))


def test_a_snap_is_left_out_of_the_features_as_a_dropped_frame_is():
    chest, feats, snapped = np.array([0.3, 2.0, 1.3]), ReachFeatures(), ReachFeatures()
    for k, t in enumerate(np.arange(0.0, 1.0, 1 / 30)):
        hand = np.array([0.4, 1.8 - 0.5 * t, 1.0])
        if k not in (20, 21):
            feats.add(float(t), hand, chest)
        snapped.add(float(t), hand + ([0.0, 0.5, 0.0] if k in (20, 21) else 0.0), chest)
    np.testing.assert_allclose(snapped.vector(np.zeros(3)), feats.vector(np.zeros(3)), atol=1e-9)


def test_the_weights_are_package_data_without_pickles_with_their_provenance():
    mlp = load_mlp(LEARNED_WEIGHTS)  # np.load(allow_pickle=False) inside
    assert mlp.mean.shape == (len(FEATURE_NAMES),)
    members = mlp.members(np.zeros(len(FEATURE_NAMES)))
    assert members.shape[1] == 3 and members.shape[0] >= 2 and np.isfinite(members).all()
    prov = provenance()
    assert {"data", "split", "seed", "model", "features", "cv", "held_out", "trained_motions"} <= set(prov)
    assert prov["features"] == list(FEATURE_NAMES)
    assert "learned_weights.npz" in {p.name for p in (Path(__file__).parents[1] / "otpviz" / "prediction").iterdir()}


def test_a_bad_weights_file_is_a_one_line_error(tmp_path):
    bad = tmp_path / "w.npz"
    bad.write_bytes(b"not an npz")
    with pytest.raises(ValueError, match="not learned-predictor weights") as exc:
        load_mlp(bad)
    assert "\n" not in str(exc.value)
    for path in (tmp_path / "missing.npz", bad):
        with pytest.raises(UnknownConfigError, match="not learned-predictor weights") as exc:
            resolve_configs([f"learned:weights_file={path}"])
        assert "\n" not in str(exc.value)
    np.savez(bad, mean=np.zeros(3), scale=np.ones(3), w0=np.zeros((1, 3, 3)), b0=np.zeros((1, 3)))
    with pytest.raises(ValueError, match="features"):
        load_mlp(bad)


def test_other_weights_can_be_named_on_the_command_line(tmp_path):
    mlp = load_mlp(LEARNED_WEIGHTS)
    other = tmp_path / "other.npz"
    zero = type(mlp)(mlp.mean, mlp.scale, tuple((w, b) for w, b in mlp.layers[:-1]) + ((mlp.layers[-1][0] * 0.0, mlp.layers[-1][1] * 0.0),))
    zero.save(other, {"note": "predicts the hand itself"})
    cfg = resolve_configs([f"learned:weights_file={other},mlp_share=1"])[0]
    pred = make_predictor(cfg, np.array([0.0, 0.0, 1.1]), np.array([0.3, 2.0, 1.3]))
    # walking at 1 m/s towards the robot: the walking prior is then the hand itself
    for t in np.arange(0.0, 1.0, 1 / 30):
        chest = np.array([0.3, 1.9 - 1.0 * t, 1.3])
        step = pred.update(float(t), chest + [0.1, -0.2, -0.3], chest)
    np.testing.assert_allclose(step.static, chest + [0.1, -0.2, -0.3], atol=1e-12)
    assert step.spread is None  # weights saved without a spread model: points only, no crash
    assert json.loads(str(np.load(other)["provenance"]))["note"] == "predicts the hand itself"


def test_eval_says_how_many_scores_are_on_motions_the_model_was_fitted_on(dev_set, tmp_path):
    """learned's networks and extended's linear prior were fitted on dev 0-249: scored on two of
    those and one held-out motion, eval counts 2 for both, in its table and its JSON; the
    paper's configurations fit nothing; learned's hesitant models also saw dev-variation's 49,
    extended's prior did not. Other weights list only what their provenance lists."""
    from otpviz.evaluation.datasets import find_motion_files, load_motion
    from otpviz.evaluation.report import format_table
    from otpviz.evaluation.runner import evaluate
    from otpviz.prediction.configs import trained_motions

    wanted = {"motion_normal_0", "motion_normal_1", "motion_normal_260"}
    motions = [load_motion(f) for f in find_motion_files([dev_set]) if f.stem in wanted]
    result = evaluate(motions, [CONFIGS["learned"], CONFIGS["extended"], CONFIGS["fix+lin+tf"]])
    assert result.n_motions == 3 and result.trained_on == {"learned": 2, "extended": 2}
    assert result.to_json()["trained_on"] == {"learned": 2, "extended": 2}
    assert "learned, extended: fitted on 2 of these 3 (by name), so their figures are optimistic" in format_table(result)
    # learned's hesitant models also saw dev-variation; extended's linear prior did not
    hesitant = set(provenance()["hesitant_motions"])
    assert len(hesitant) == 49 and hesitant <= trained_motions(CONFIGS["learned"])
    assert not hesitant & trained_motions(CONFIGS["extended"])
    other = tmp_path / "w.npz"
    load_mlp(LEARNED_WEIGHTS).save(other, {"trained_motions": ["motion_normal_260"]}, None, None)
    cfg = resolve_configs([f"learned:weights_file={other}"])[0]
    assert trained_motions(cfg) == trained_motions(CONFIGS["extended"]) | {"motion_normal_260"}
    assert evaluate(motions, [cfg]).trained_on == {cfg.name: 3}


def test_a_snap_and_a_dropped_frame_do_not_throw_the_walking_prior_off():
    """A walker reaching on the fly (the MLP's case): the keypoint snapping 0.5 m away for 2
    frames, or a frame missing, moves the prediction by little and not for long."""
    from test_extended import run, walking_take

    m = walking_take()
    clean = run(m, cfg="learned")
    k = int(np.searchsorted(m.t, 1.0))
    hand = m.hand.copy()
    hand[k : k + 2] += [0.0, 0.5, 0.0]
    snapped = run(m, hand=hand, cfg="learned")
    keep = np.ones(len(m.t), bool)
    keep[k] = False
    dropped = run(m, hand=m.hand[keep], t=m.t[keep], cfg="learned")
    by_t = {s.t: s.integrated for s in clean}
    for steps in (snapped, dropped):
        assert np.linalg.norm(steps[-1].integrated - clean[-1].integrated) < 0.02
        later = [np.linalg.norm(s.integrated - by_t[s.t]) for s in steps if s.t > m.t[k + 5] and s.integrated is not None]
        assert later and max(later) < 0.02  # 4.6 cm with the snap not left out
    assert np.linalg.norm(clean[-1].integrated - m.reference_otp) < 0.03


def test_the_walking_prior_moves_no_faster_than_its_limit():
    """limit_speed in closed form, and in learned: a chest that jumps 0.8 m sideways (a body
    track re-anchoring on the arm) moves the walking prior by max_prior_speed_mps * dt a frame."""
    from otpviz.kinematics import limit_speed
    from test_extended import walking_take

    a, b = np.array([0.0, 0.0, 1.0]), np.array([0.3, 0.4, 1.0])  # 0.5 m apart
    np.testing.assert_allclose(limit_speed(a, b, 0.1, 1.0), [0.06, 0.08, 1.0], atol=1e-12)  # 0.1 m along a -> b
    np.testing.assert_allclose(limit_speed(a, b, 1.0, 1.0), b)  # within reach: unchanged
    m = walking_take()
    chest = m.chest.copy()
    k = int(np.searchsorted(m.t, 1.2))
    chest[k:] += [0.8, 0.0, 0.0]  # (0.5 m moves the trees' half of the prior too little to tell)
    top = {}
    for limit in (1.0, 100.0):
        pred = make_predictor(resolve_configs([f"learned:max_prior_speed_mps={limit}"])[0], m.robot_position, m.human_position)
        priors = []  # (t, walking prior) of consecutive walking steps
        for i, t in enumerate(m.t):
            s = pred.update(float(t), m.hand[i], chest[i])
            if s.static is not None and s.phase is not Phase.ENDED and pred.spread_inputs[0] == WALKING:
                priors.append((s.t, s.static))
        speeds = [np.linalg.norm(p1 - p0) / (t1 - t0) for (t0, p0), (t1, p1) in zip(priors, priors[1:])]
        top[limit] = max(speeds)
    assert 0.9 < top[1.0] <= 1.0 + 1e-9  # held at the limit ...
    assert top[100.0] > 1.5  # ... where the jump alone moves it faster


def _with_time_to_transfer(tmp_path, seconds: float | None) -> str:
    """The shipped weights, with a time-to-transfer network that always says ``seconds`` (None:
    without one)."""
    mlp = load_mlp(LEARNED_WEIGHTS)
    ttt = None
    if seconds is not None:
        ttt = load_time_to_transfer(LEARNED_WEIGHTS)
        (w, b) = ttt.layers[-1]
        ttt = type(ttt)(ttt.mean, ttt.scale, (*ttt.layers[:-1], (w * 0.0, b * 0.0 + seconds)))
    path = tmp_path / f"ttt_{seconds}.npz"
    mlp.save(path, {}, load_spread(LEARNED_WEIGHTS), ttt)
    return str(path)


def test_a_walking_reach_ends_when_the_time_to_transfer_runs_out(tmp_path):
    """The end of a walker's reach is the time-to-transfer network's: a network that always says
    "now" ends it at the first step with the hand within end_near_robot_m of the robot; one that
    always says "in 1 s" never ends it; without one, the end is extended's (and with the linear
    prior alone, learned is extended, step for step)."""
    from test_extended import walking_take

    m = walking_take()

    def run(weights, **kw):
        cfg = resolve_configs([f"learned:weights_file={weights}" + "".join(f",{k}={v}" for k, v in kw.items())])[0]
        pred = make_predictor(cfg, m.robot_position, m.human_position)
        return [pred.update(float(t), m.hand[k], m.chest[k]) for k, t in enumerate(m.t)], cfg

    now, cfg = run(_with_time_to_transfer(tmp_path, -0.5))
    near = np.hypot(m.hand[:, 0] - m.robot_position[0], m.hand[:, 1] - m.robot_position[1]) <= cfg.end_near_robot_m
    k_end = next(k for k, s in enumerate(now) if s.phase is Phase.ENDED)
    assert k_end == int(np.argmax(near)) and now[k_end].t0 is not None
    np.testing.assert_allclose(now[k_end].integrated, m.hand[k_end])
    # each step says what the network said, from the first prediction to the end; then nothing
    k_start = next(k for k, s in enumerate(now) if s.t0 is not None)
    assert k_start < k_end and all(s.time_to_transfer_s is None for s in now[:k_start])
    assert [s.time_to_transfer_s for s in now[k_start : k_end + 1]] == pytest.approx([-0.5] * (k_end + 1 - k_start))
    assert all(s.time_to_transfer_s is None for s in now[k_end + 1 :])
    later, _ = run(_with_time_to_transfer(tmp_path, 1.0))
    assert all(s.phase is not Phase.ENDED for s in later)
    assert all(s.time_to_transfer_s == pytest.approx(1.0) for s in later if s.t0 is not None)
    fallback, _ = run(_with_time_to_transfer(tmp_path, None), mlp_share=0)
    extended = make_predictor(CONFIGS["extended"], m.robot_position, m.human_position)
    for s, k in zip(fallback, range(len(m.t))):
        e = extended.update(float(m.t[k]), m.hand[k], m.chest[k])
        assert s.phase is e.phase and (s.integrated is None) == (e.integrated is None)
        assert s.time_to_transfer_s is None and e.time_to_transfer_s is None  # no network, no estimate
        if e.integrated is not None:
            np.testing.assert_allclose(s.integrated, e.integrated, atol=1e-12)
    assert fallback[-1].phase is Phase.ENDED


def test_a_hand_lost_near_the_robot_ends_the_reach_when_its_time_runs_out(tmp_path):
    """Frames without a hand (``coast``) hold the last prediction and count its time to the
    transfer down: with a network that says 0.3 s, a hand lost within end_near_robot_m of the
    robot ends the reach 0.3 s after it was last seen, at the last prediction; one lost farther
    out never ends it. Updates after the end stay ended."""
    from test_extended import walking_take

    m = walking_take()
    cfg = resolve_configs([f"learned:weights_file={_with_time_to_transfer(tmp_path, 0.3)}"])[0]
    near = np.hypot(m.hand[:, 0] - m.robot_position[0], m.hand[:, 1] - m.robot_position[1]) <= cfg.end_near_robot_m

    def until(k_last):
        """A predictor fed the frames up to ``k_last``, and its steps."""
        pred = make_predictor(cfg, m.robot_position, m.human_position)
        return pred, [pred.update(float(m.t[k]), m.hand[k], m.chest[k]) for k in range(k_last + 1)]

    k_near = int(np.argmax(near))
    pred, steps = until(k_near)
    last = steps[-1]
    assert last.t0 is not None and last.phase is not Phase.ENDED and last.time_to_transfer_s == pytest.approx(0.3)
    t_seen = float(m.t[k_near])
    for dt in (0.1, 0.2, 0.29):
        held = pred.coast(t_seen + dt)
        assert held.phase is last.phase and held.t == t_seen + dt and held.events == ()
        assert held.time_to_transfer_s == pytest.approx(0.3 - dt)
        np.testing.assert_array_equal(held.integrated, last.integrated)
    end = pred.coast(t_seen + 0.31)
    assert end.phase is Phase.ENDED and end.events == (Event.END_TIME,)
    np.testing.assert_array_equal(end.integrated, last.integrated)
    after = [pred.coast(t_seen + 0.35), pred.update(t_seen + 0.4, m.hand[-1], m.chest[-1])]
    assert all(s.phase is Phase.ENDED and s.events == () and s.time_to_transfer_s is None for s in after)
    np.testing.assert_array_equal(after[-1].integrated, last.integrated)

    k_far = next(k for k, s in enumerate(until(len(m.t) - 1)[1]) if s.t0 is not None)
    assert not near[k_far]
    pred, steps = until(k_far)
    last = steps[-1]
    far = pred.coast(float(m.t[k_far]) + 2.0)
    assert far.phase is last.phase and far.time_to_transfer_s == pytest.approx(0.3 - 2.0)


@pytest.mark.parametrize("name", ["fix+lin+tf", "extended"])
def test_the_models_that_need_the_hand_hold_their_prediction_without_it(name):
    """paper's and extended's coast: the last step, stamped with the frame's time, no events;
    before any observation, idle."""
    from test_extended import walking_take

    m = walking_take()
    pred = make_predictor(CONFIGS[name], m.robot_position, m.human_position)
    assert pred.coast(0.0).phase is Phase.IDLE
    idle = [pred.update(float(t), m.hand[k], m.chest[k]) for k, t in enumerate(m.t[:3])][-1]
    held = pred.coast(float(m.t[3]))
    assert idle.phase is held.phase is Phase.IDLE and held.speed_mps == idle.speed_mps
    assert name == "extended" or idle.speed_mps > 0  # extended's is the hand's speed relative to the chest
    pred = make_predictor(CONFIGS[name], m.robot_position, m.human_position)
    steps = [pred.update(float(t), m.hand[k], m.chest[k]) for k, t in enumerate(m.t[:45])]
    k = next(k for k, s in enumerate(steps) if s.integrated is not None)
    assert steps[-1].integrated is not None and k < 44
    for dt in (0.1, 5.0):
        held = pred.coast(float(m.t[44]) + dt)
        assert held.phase is steps[-1].phase and held.t == float(m.t[44]) + dt and held.events == ()
        np.testing.assert_array_equal(held.integrated, steps[-1].integrated)


def _two_trees() -> Trees:
    """Two trees of depth 2 on features 0 and 1, with 1-D leaves written out: tree 0 splits
    x0 > 0 then x1 > 1 (left) or never (right: infinite threshold); tree 1 splits x1 > -1 only."""
    inf = np.inf
    feature = np.array([[0, 1, 0], [1, 0, 0]])
    threshold = np.array([[0.0, 1.0, inf], [-1.0, inf, inf]])
    leaf = np.array([[[1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0], [99.0, 0, 0]], [[10.0, 0, 0], [99.0, 0, 0], [20.0, 0, 0], [99.0, 0, 0]]])
    return Trees(np.array([0.5, 0.0, -1.0]), feature, threshold, leaf)


def test_trees_walk_to_the_leaf_their_thresholds_say():
    """Closed form on two hand-written trees: x = (x0, x1) reaches, in tree 0, leaf 0 (x0 <= 0,
    x1 <= 1), 1 (x0 <= 0, x1 > 1) or 2 (x0 > 0: the right node does not split), in tree 1 leaf 0
    (x1 <= -1) or 2; out = baseline + the two leaves."""
    trees = _two_trees()
    x = np.zeros(len(FEATURE_NAMES))
    for (x0, x1), expected in {(-1.0, 0.0): 1 + 20, (0.0, 1.5): 2 + 20, (0.5, 5.0): 3 + 20, (0.5, -1.0): 3 + 10, (-3.0, -2.0): 1 + 10}.items():
        x[:2] = x0, x1
        np.testing.assert_allclose(trees(x), [0.5 + expected, 0.0, -1.0], atol=1e-12)


def test_the_walking_prior_averages_the_networks_and_the_trees(tmp_path):
    """Networks that predict the hand itself and trees that predict a constant c: with the MLP's
    whole share, a walker's prior is hand + c / 2; without trees it is the hand."""
    mlp = load_mlp(LEARNED_WEIGHTS)
    zero = type(mlp)(mlp.mean, mlp.scale, tuple(mlp.layers[:-1]) + ((mlp.layers[-1][0] * 0.0, mlp.layers[-1][1] * 0.0),))
    c = np.array([0.04, -0.1, 0.06])
    const = _two_trees()
    const = Trees(c, const.feature, const.threshold, const.leaf * 0.0)
    prior = {}
    for name, trees in (("trees", const), ("none", None)):
        path = tmp_path / f"{name}.npz"
        zero.save(path, {}, None, None, trees)
        pred = make_predictor(resolve_configs([f"learned:weights_file={path},mlp_share=1"])[0], np.array([0.0, 0.0, 1.1]), np.array([0.3, 2.0, 1.3]))
        for t in np.arange(0.0, 1.0, 1 / 30):
            chest = np.array([0.3, 1.9 - 1.0 * t, 1.3])
            step = pred.update(float(t), chest + [0.1, -0.2, -0.3], chest)
        prior[name] = step.static - (chest + [0.1, -0.2, -0.3])
    np.testing.assert_allclose(prior["trees"], c / 2, atol=1e-12)
    np.testing.assert_allclose(prior["none"], 0.0, atol=1e-12)


def test_a_standing_person_before_a_reach_gets_the_learnt_prior(tmp_path):
    """A hesitant person who walks in and stops 1.6 m out: before any reach, learned's prediction
    is its learnt prior (here, with networks that predict the hand itself, the hand), where
    extended's is the paper's half-way point between robot and chest. A person standing there
    since first seen (the paper's setting) gets the half-way point from both."""
    mlp = load_mlp(LEARNED_WEIGHTS)
    zero = type(mlp)(mlp.mean, mlp.scale, tuple(mlp.layers[:-1]) + ((mlp.layers[-1][0] * 0.0, mlp.layers[-1][1] * 0.0),))
    path = tmp_path / "hand.npz"
    zero.save(path, {})
    robot, chest = np.array([0.0, 0.0, 1.1]), np.array([0.3, 1.6, 1.3])
    hand = chest + [0.2, 0.0, -0.35]
    for name in (f"learned:weights_file={path},mlp_share=1", "extended"):
        for came_in in (True, False):
            pred = make_predictor(resolve_configs([name])[0], robot, chest + [0.0, 1.0 * came_in, 0.0])
            for t in np.arange(0.0, 2.5, 1 / 30):
                here = chest + [0.0, max(1.0 - t, 0.0) * came_in, 0.0]  # in at 1 m/s, then 1.5 s still
                step = pred.update(float(t), here + (hand - chest), here)
            assert step.phase is Phase.FIXATION  # (a walker's prior would be extended's linear one)
            expected = hand if name != "extended" and came_in else 0.5 * (robot + chest)
            np.testing.assert_allclose(step.integrated, expected, atol=1e-9)


def test_bad_trees_are_a_one_line_error_naming_the_file(tmp_path):
    mlp = load_mlp(LEARNED_WEIGHTS)
    trees = _two_trees()
    for name, bad in {"feature": Trees(trees.baseline, trees.feature + 100, trees.threshold, trees.leaf),
                      "nan": Trees(trees.baseline, trees.feature, trees.threshold * np.nan, trees.leaf),
                      "text": Trees(trees.baseline, trees.feature, trees.threshold, trees.leaf.astype(str))}.items():
        path = tmp_path / f"{name}.npz"
        mlp.save(path, {}, None, None, bad)
        with pytest.raises(UnknownConfigError, match="bad trees") as exc:
            resolve_configs([f"learned:weights_file={path}"])
        assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def test_bad_hesitant_models_are_a_one_line_error_naming_the_file(tmp_path):
    w = load_weights(LEARNED_WEIGHTS)
    good = _shifted(w, np.zeros(3))
    short = type(w.mlp)(w.mlp.mean[:5], w.mlp.scale[:5], w.mlp.layers)
    for name, bad, says in (("prior", OtpModels(good.mlp, good.trees, good.walking_weights[:5]), "bad hesitant linear prior"),
                            ("nan", OtpModels(good.mlp, good.trees, good.walking_weights * np.nan), "bad hesitant linear prior"),
                            ("trees", OtpModels(good.mlp, Trees(good.trees.baseline, good.trees.feature + 100,
                                                                good.trees.threshold, good.trees.leaf), good.walking_weights),
                             "bad trees"),
                            ("net", OtpModels(short, good.trees, good.walking_weights), r"a network on \(5,\) features")):
        path = tmp_path / f"{name}.npz"
        w.mlp.save(path, {}, w.spread, w.time_to_transfer, w.trees, bad)
        with pytest.raises(UnknownConfigError, match=says) as exc:
            resolve_configs([f"learned:weights_file={path}"])
        assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def test_a_tracked_recording_is_the_pipelines_hand_and_chest_with_the_sidecars_reference():
    """The bundled recording through the depth pipeline (tracked_motion): the frames where the
    hand is tracked, near the sidecar's ground truth, in the sidecar's frame."""
    from otpviz.evaluation.recordings import tracked_motion
    from otpviz.sources.annotations import read_annotation

    path = Path(__file__).resolve().parents[1] / "recordings/standing_handover.db3"
    ann = read_annotation(path)
    m = tracked_motion(path)
    assert m.name == "standing_handover" and 0.8 * ann.raw["n_frames"] <= len(m.t) <= ann.raw["n_frames"]
    assert np.all(np.diff(m.t) > 0) and np.isfinite(m.hand).all() and m.chest.shape == m.hand.shape
    assert np.isfinite(m.chest).all(axis=1).mean() > 0.8
    errors = np.linalg.norm(m.hand - np.array([ann.truth_at(t) for t in m.t]), axis=1)
    assert np.median(errors) < 0.03
    np.testing.assert_array_equal(m.reference_otp, ann.reference_otp)
    np.testing.assert_array_equal(m.robot_position, ann.robot_position)
    assert m.transfer_time == ann.transfer_time


def test_the_predicted_spread_is_calibrated_on_held_out_dev_motions(dev_set):
    """The shipped spread model was fitted on cross-validated predictions of dev 0-249 (90 % of
    their frames inside); on 250-299, which nothing was fitted on, the 90 % region still holds
    the reference OTP in 75-97 % of the frames (81 % when it was shipped: those motions are
    harder, every figure of learned is lower there). Every step with a prediction has one."""
    from otpviz.evaluation.datasets import find_motion_files, load_motion
    from otpviz.evaluation.runner import evaluate

    assert load_spread(LEARNED_WEIGHTS) is not None
    held = [m for m in map(load_motion, find_motion_files([dev_set])) if m.valid and int(m.name.rsplit("_", 1)[1]) >= 250]
    result = evaluate(held, [CONFIGS["learned"]])
    coverage = result.to_json()["configs"]["learned"]["spread_coverage_90"]
    assert 0.75 <= coverage <= 0.97
    for score in result.scores["learned"]:
        tr = score.trace
        has = np.isfinite(tr.integrated).all(axis=1)
        assert (np.isfinite(tr.spread[has]).all() and (tr.spread[has] > 0).all()) and np.isnan(tr.spread[~has]).all()


def _gate_along(distance_at, until_s: float) -> tuple[dict[float, bool], bool]:
    """Hesitation fed a chest at ``distance_at(t)`` m from the robot at 30 fps: (t -> hesitated,
    approached at the end)."""
    gate, out = Hesitation(), {}
    for k in range(round(until_s * 30) + 1):
        t = k / 30
        gate.add(t, distance_at(t))
        out[round(t, 4)] = gate.hesitated(t)
    return out, gate.approached


def test_hesitation_is_a_stall_or_a_step_back_within_the_last_seconds():
    """Closed form, the gate's distance sampled every 0.1 s: a chest that comes 0.3 m nearer in
    less than 1.5 s (0.25 m/s: in 1.2 s) never stalls; at 0.15 m/s (0.3 m in 2 s) and standing
    still it has stalled once 1.5 s have passed; walking in at 1 m/s and stopping at t = 1 s, 1.5 s
    after it was last 0.3 m farther out (t = 0.7 s). A step back counts once it is more than 0.1 m
    back from the nearest, and the hesitation holds for 4 s after the last of it. Only a chest
    that has come 0.3 m nearer has approached."""
    g, approached = _gate_along(lambda t: 5.0 - 0.25 * t, 10.0)
    assert not any(g.values()) and approached
    for speed in (0.15, 0.0):
        g, approached = _gate_along(lambda t: 3.0 - speed * t, 6.0)
        assert not any(v for t, v in g.items() if t <= 1.5) and all(v for t, v in g.items() if t >= 1.6)
        assert approached is (speed > 0)
    g, _ = _gate_along(lambda t: 4.0 - min(t, 1.0), 6.0)
    assert not any(v for t, v in g.items() if t < 2.15) and all(v for t, v in g.items() if t >= 2.3)
    # in at 1 m/s to 2 m (t = 2), back at 0.5 m/s for 0.4 s (0.2 m), in again at 1 m/s
    step_back = lambda t: 4.0 - t if t <= 2.0 else 2.0 + 0.5 * (t - 2.0) if t <= 2.4 else 2.2 - (t - 2.4)  # noqa: E731
    g, _ = _gate_along(step_back, 9.0)
    assert not any(v for t, v in g.items() if t < 2.2)
    assert all(v for t, v in g.items() if 2.3 <= t <= 6.4)  # > 0.1 m back from t = 2.2 s to 2.5 s; then 4 s
    assert not any(v for t, v in g.items() if t >= 6.6)


def _shifted(w, d: np.ndarray) -> OtpModels:
    """The walk-by models of ``w`` with every prediction moved by ``d`` (m): the networks' output
    biases, the trees' baseline and the linear prior's constant row."""
    mlp = w.mlp
    last_w, last_b = mlp.layers[-1]
    prior = np.array(CONFIGS["learned"].walking_weights, float)
    prior[0] += d
    return OtpModels(type(mlp)(mlp.mean, mlp.scale, (*mlp.layers[:-1], (last_w, last_b + d))),
                     Trees(w.trees.baseline + d, w.trees.feature, w.trees.threshold, w.trees.leaf), prior)


def test_once_the_approach_hesitates_the_prior_is_the_hesitant_models(tmp_path):
    """Weights whose hesitant models are the walk-by ones moved by d. A person walks in from 4 m
    at 1 m/s, stands 3 m out from t = 1 s to 4 s, then walks in at 0.3 m/s. They have stalled
    (the gate samples every 0.1 s) until they have come 0.3 m nearer than where they stood (t = 5
    s), and count as hesitant for 4 s after (to about 9 s: the last stalled sample + 4 s). So the
    prediction starts (within 2 m, at 7.4 s) with the walk-by prior + d (the networks', the trees'
    and the linear prior's shares all moved by d), and the walk-by prior comes back then. Each
    switch is an event of the step where it is seen. The weights file round-trips them."""
    w = load_weights(LEARNED_WEIGHTS)
    d = np.array([0.03, -0.02, 0.01])
    hesitant = _shifted(w, d)
    paths = {}
    for name, models in (("walk-by", None), ("gated", hesitant)):
        paths[name] = tmp_path / f"{name}.npz"
        w.mlp.save(paths[name], {}, w.spread, w.time_to_transfer, w.trees, models)
    back = load_weights(paths["gated"]).hesitant
    np.testing.assert_array_equal(back.walking_weights, hesitant.walking_weights)
    np.testing.assert_array_equal(back.mlp.layers[-1][1], hesitant.mlp.layers[-1][1])
    np.testing.assert_array_equal(back.trees.baseline, hesitant.trees.baseline)
    assert load_weights(paths["walk-by"]).hesitant is None
    robot = np.array([0.0, 0.0, 1.1])
    steps = {}
    for name, path in paths.items():
        pred = make_predictor(resolve_configs([f"learned:weights_file={path},max_prior_speed_mps=1000"])[0],
                              robot, np.array([0.2, 4.0, 1.3]))
        steps[name] = []
        for k in range(round(9.5 * 30)):
            t = k / 30
            chest = np.array([0.2, 4.0 - min(t, 1.0) - 0.3 * max(t - 4.0, 0.0), 1.3])
            steps[name].append(pred.update(t, chest + [0.15, -0.25, -0.3], chest))
    on = []
    for a, b in zip(steps["walk-by"], steps["gated"]):
        assert a.phase is b.phase and a.phase is not Phase.ENDED
        if a.static is not None:
            diff = b.static - a.static
            assert np.allclose(diff, 0.0, atol=1e-9) or np.allclose(diff, d, atol=1e-9), (a.t, diff)
            on.append(bool(np.allclose(diff, d, atol=1e-9)))
    started = next(s.t for s in steps["gated"] if s.phase is not Phase.IDLE)
    over = started + on.index(False) / 30
    assert 7.3 <= started <= 7.5 and on[0] and 8.75 <= over <= 9.1 and not any(on[on.index(False):])
    events = [(round(s.t, 6), e) for s in steps["gated"] for e in s.events if e in (Event.HESITATED, Event.HESITATION_OVER)]
    assert events == [(round(started, 6), Event.HESITATED), (round(over, 6), Event.HESITATION_OVER)]
    assert not any(e in (Event.HESITATED, Event.HESITATION_OVER) for s in steps["walk-by"] for e in s.events)
