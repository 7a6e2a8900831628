"""The evaluation protocol: closed-form checks of the metrics, eval on real dev motions, round
trips through motion files."""

import json
from dataclasses import replace

import numpy as np
import pytest

from rrd_read import chunks_by_path

from otpviz.evaluation.datasets import DataError, find_motion_files, load_motion, save_motion
from otpviz.evaluation.metrics import Trace, convergence_fraction, in_force_index, score_motion, summarize
from otpviz.evaluation.runner import evaluate
from otpviz.evaluation.synthetic import static_handover_set
from otpviz.prediction.configs import CONFIGS, resolve_configs
from otpviz.types import Phase, PredictionStep


def test_convergence_fraction_closed_form():
    t = np.arange(11) / 10  # t0 = 0, T = 1
    inside = np.array([0, 0, 1, 0, 1, 1, 1, 1, 1, 1, 1], bool)
    assert convergence_fraction(t, inside, 0.0, 1.0) == pytest.approx(0.4)
    inside[-1] = False
    assert convergence_fraction(t, inside, 0.0, 1.0) is None  # outside at the transfer: never
    assert convergence_fraction(t, np.ones(11, bool), 0.0, 1.0) == 0.0
    assert convergence_fraction(t, np.ones(11, bool), 1.2, 1.0) is None  # intent after the transfer
    # frames after T do not matter
    inside = np.array([0, 0, 0, 0, 0, 1, 1, 1, 1, 0, 0], bool)
    assert convergence_fraction(t, inside, 0.0, 0.8) == pytest.approx(5 / 8)


def test_in_force_index():
    t = np.array([0.0, 0.1, 0.2])
    assert in_force_index(t, 0.15) == 1 and in_force_index(t, 0.2) == 2 and in_force_index(t, -0.1) is None


def _steps(times, points, t0_index, end_index):
    out = []
    for k, (t, p) in enumerate(zip(times, points)):
        if k < t0_index:
            out.append(PredictionStep(t=t, phase=Phase.IDLE))
        else:
            phase = Phase.ENDED if k >= end_index else Phase.BLENDING
            out.append(PredictionStep(t=t, phase=phase, integrated=np.asarray(p, float), t0=times[t0_index]))
    return out


def test_score_motion_closed_form():
    ref = np.array([0.0, 0.5, 1.0])
    t = np.arange(10) / 10
    # error along y: 0.3 until t=0.5, then 0.12, then 0.05 from t=0.7; prediction ends at t=0.8
    ey = np.array([0, 0, 0.3, 0.3, 0.3, 0.3, 0.12, 0.05, 0.05, 0.05])
    pts = ref + np.column_stack([np.zeros(10), ey, np.zeros(10)])
    trace = Trace.from_steps(_steps(t, pts, t0_index=2, end_index=8))
    s = score_motion("m", "c", trace, ref, transfer_time=1.2)
    assert s.t0 == pytest.approx(0.2) and s.end_time == pytest.approx(0.8)
    np.testing.assert_allclose(s.end_error, [0, 0.05, 0])
    np.testing.assert_allclose(s.max_error, [0, 0.3, 0])
    assert s.in_coarse and s.end_inside(0.10)
    assert s.convergence[0.10] == pytest.approx((0.7 - 0.2) / (1.2 - 0.2))
    assert s.convergence[0.15] == pytest.approx((0.6 - 0.2) / (1.2 - 0.2))
    # T - 0.5 = 0.7: in force is frame 7 (0.05 error); T - 0.2 = 1.0 → frame 9 (frozen 0.05)
    assert s.lead[0.5] == {0.10: True, 0.15: True} and s.lead[0.2] == {0.10: True, 0.15: True}
    late = score_motion("m", "c", trace, ref, transfer_time=0.9)
    assert late.lead[0.5] == {0.10: False, 0.15: False}  # at 0.4 the error is 0.3
    assert s.end_lag_s == pytest.approx(0.8 - 1.2) and late.end_lag_s == pytest.approx(0.8 - 0.9)


def test_end_timing_counts_ends_on_time_early_late_and_never():
    """Ends 0.1 s (3 frames) late, 0.3 s early and 0.2 s late, and one that never comes: a
    quarter each, and the median of the three ends' lags."""
    t = np.arange(30) / 30
    pts = np.zeros((30, 3))
    scores = [score_motion("m", "c", Trace.from_steps(_steps(t, pts, t0_index=2, end_index=end)), np.zeros(3), tt)
              for end, tt in ((18, 0.5), (9, 0.6), (21, 0.5))]
    never = Trace.from_steps(_steps(t, pts, t0_index=2, end_index=99))
    assert not never.ended and never.end == 29  # scored at its last frame
    scores.append(score_motion("m", "c", never, np.zeros(3), 0.5))
    assert [s.end_lag_s for s in scores[:3]] == pytest.approx([0.1, -0.3, 0.2]) and scores[3].end_lag_s is None
    timing = summarize(scores)["end_timing"]
    assert {k: timing[k] for k in ("on_time", "early", "late", "never")} == {"on_time": 0.25, "early": 0.25, "late": 0.25, "never": 0.25}
    assert timing["lag_median_s"] == pytest.approx(0.1)


def test_a_withdrawn_prediction_is_not_scored_the_one_started_after_it_is():
    """Outputs 0.5 m off on frames 1-3, withdrawn (no output) on 4-5, then a new prediction from
    frame 6, 0.05 m off, ending at 8: the coarse box, the convergence and the end are the new
    one's, from its own t_0, whether the first had ended or not; the motion counts as withdrawn.
    A prediction withdrawn and never started again is scored up to its last output."""
    t = np.arange(10) / 10
    ref = np.zeros(3)
    out = {1: 0.5, 2: 0.5, 3: 0.5, 6: 0.05, 7: 0.05, 8: 0.05, 9: 0.05}
    steps = [PredictionStep(t=x, phase=Phase.IDLE) if k not in out else PredictionStep(
        t=x, phase=Phase.ENDED if k >= 8 else Phase.FIXATION, integrated=np.array([out[k], 0.0, 0.0]),
        t0=0.1 if k < 4 else 0.6) for k, x in enumerate(t)]
    trace = Trace.from_steps(steps)
    assert (trace.first, trace.end, trace.t0, trace.restarts, trace.ended) == (6, 8, 0.6, 1, True)
    # the same when the first prediction had ended (at 3) before it was withdrawn
    ended_first = Trace.from_steps([replace(x, phase=Phase.ENDED) if k == 3 else x for k, x in enumerate(steps)])
    assert (ended_first.first, ended_first.end, ended_first.t0, ended_first.restarts) == (6, 8, 0.6, 1)
    s = score_motion("m", "c", trace, ref, transfer_time=0.8)
    assert s.in_coarse and s.convergence[0.10] == 0.0 and s.end_inside(0.10)
    assert s.lead[0.2] == {0.10: True, 0.15: True}  # 0.6: the new prediction's first frame
    assert score_motion("m", "c", trace, ref, transfer_time=0.9).lead[0.5] == {0.10: False, 0.15: False}  # 0.4: none
    gone = Trace.from_steps(steps[:6])  # withdrawn at 4, never again
    assert (gone.first, gone.end, gone.restarts, gone.ended) == (1, 3, 0, False)
    assert not score_motion("m", "c", gone, ref, transfer_time=0.8).in_coarse
    again = summarize([s, score_motion("m", "c", gone, ref, 0.8)])
    assert again["end_timing"]["withdrawn"] == 0.5 and again["coarse_box"]["all"] == 0.5


def test_no_prediction_counts_as_miss_and_never_converged():
    t = np.arange(5) / 10
    trace = Trace.from_steps([PredictionStep(t=x, phase=Phase.IDLE) for x in t])
    s = score_motion("m", "c", trace, np.zeros(3), 0.3)
    summary = summarize([s])
    assert summary["coarse_box"]["all"] == 0.0 and summary["end_10cm"] == 0.0
    assert summary["converged_10cm"] == 0.0 and summary["convergence_10cm_median"] == 1.0
    assert summary["end_error_median"] == {"x": None, "y": None, "z": None}
    assert summary["lead"]["0.5"]["in_15cm"] == 0.0
    assert summary["end_timing"]["never"] == 1.0 and summary["end_timing"]["lag_median_s"] is None


def test_motion_files_round_trip(tmp_path):
    motions = static_handover_set(3, seed=7)
    for m in motions:
        save_motion(m, tmp_path)
    back = [load_motion(f) for f in find_motion_files([tmp_path])]
    assert [m.name for m in back] == [m.name for m in motions]
    for a, b in zip(motions, back):
        np.testing.assert_allclose(a.hand, b.hand, atol=6e-5)
        np.testing.assert_allclose(a.chest, b.chest, atol=6e-5)
        np.testing.assert_allclose(a.reference_otp, b.reference_otp, atol=6e-5)
        assert a.transfer_time == pytest.approx(b.transfer_time, abs=1e-4)


def test_synthetic_static_handovers_end_inside_the_fine_box_with_the_paper_method():
    result = evaluate(static_handover_set(30, seed=2), resolve_configs(["paper"]))
    s = summarize(result.scores["paper"])
    assert s["end_10cm"] >= 0.8  # the paper's setting: the method reaches the OTP at the end
    assert s["coarse_box"]["all"] >= 0.6


def test_invalid_motions_are_skipped_and_counted(tmp_path):
    a, b = static_handover_set(2, seed=1)
    b.valid = False
    for m in (a, b):
        save_motion(m, tmp_path)
    result = evaluate([load_motion(f) for f in find_motion_files([tmp_path])], resolve_configs(["paper"]))
    assert result.n_motions == 1 and result.n_skipped == 1


def test_eval_on_dev_motions_shape_range_determinism(dev_set):
    files = [dev_set / f"motion_normal_{k}.csv" for k in range(6)]
    motions = [load_motion(f) for f in files]
    configs = resolve_configs(["all"])
    j1 = evaluate(motions, configs).to_json()
    j2 = evaluate(motions, configs).to_json()
    assert json.dumps(j1, sort_keys=True) == json.dumps(j2, sort_keys=True)
    assert set(j1) == {"n_motions", "n_skipped", "skipped", "configs", "motions", "trained_on"}
    assert j1["trained_on"] == {"extended": j1["n_motions"], "learned": j1["n_motions"]}  # all fitted on 0-249
    assert j1["n_motions"] + j1["n_skipped"] == 6
    assert list(j1["configs"]) == list(CONFIGS)
    for summary in j1["configs"].values():
        assert set(summary) == {
            "coarse_box", "end_10cm", "end_15cm", "converged_10cm", "convergence_10cm_median",
            "converged_15cm", "convergence_15cm_median", "end_error_median", "lead", "spread_coverage_90", "end_timing",
        }
        assert set(summary["coarse_box"]) == {"x", "y", "z", "all"}
        timing = summary["end_timing"]
        assert sum(timing[k] for k in ("on_time", "early", "late", "never")) == pytest.approx(1.0)
        assert set(summary["lead"]) == {"0.2", "0.5"}
        fractions = [*summary["coarse_box"].values(), summary["end_10cm"], summary["end_15cm"],
                     summary["converged_10cm"], summary["convergence_10cm_median"],
                     *(v for L in summary["lead"].values() for v in L.values())]
        assert all(0.0 <= f <= 1.0 for f in fractions)
        assert summary["end_15cm"] >= summary["end_10cm"]
        assert all(e is None or 0 <= e < 5 for e in summary["end_error_median"].values())
    # only learned predicts a 90 % region
    assert [n for n, s in j1["configs"].items() if s["spread_coverage_90"] is not None] == ["learned"]
    assert 0.0 <= j1["configs"]["learned"]["spread_coverage_90"] <= 1.0
    assert len(j1["motions"]) == len(CONFIGS) * j1["n_motions"]
    rec = j1["motions"][0]
    assert {"name", "config", "t0", "end_error", "in_coarse", "convergence_10cm"} <= set(rec)


def test_dev_set_reproduces_the_published_straightforward_figures(dev_set):
    """The dataset README quotes, for a straightforward implementation of the paper's method:
    coarse z 81 %, end inside 10 cm 9 %, 15 cm 12 %. Within a few points."""
    motions = [load_motion(f) for f in find_motion_files([dev_set])]
    result = evaluate(motions, resolve_configs(["paper"]))
    assert result.n_motions == 291 and result.n_skipped == 9
    s = summarize(result.scores["paper"])
    assert abs(s["coarse_box"]["z"] - 0.81) <= 0.06
    assert abs(s["end_10cm"] - 0.09) <= 0.03
    assert abs(s["end_15cm"] - 0.12) <= 0.03


def test_loader_errors_name_file_and_problem(tmp_path):
    (tmp_path / "m.csv").write_text("time,x,y,z\n0,0,0,0\n0.1,0,0,0\n")
    (tmp_path / "m.json").write_text("{}")
    with pytest.raises(DataError, match=r"m\.json: missing key"):
        load_motion(tmp_path / "m.csv")
    m = static_handover_set(1)[0]
    save_motion(m, tmp_path)
    csv = tmp_path / f"{m.name}.csv"
    csv.write_text("time,x,y,z\n0,0,0,0\n")
    with pytest.raises(DataError, match="bad header"):
        load_motion(csv)
    csv.write_text("t,x,y,z\n0,0,0,0\n0.1,nan,0,0\n")
    with pytest.raises(DataError, match="row 2"):
        load_motion(csv)
    with pytest.raises(DataError, match="no such file"):
        find_motion_files([tmp_path / "absent"])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataError, match="no motions"):
        find_motion_files([empty])


def test_a_recordings_time_span_counts_lost_frames():
    """The transfer time is checked against the frames' times, not the predictions': a track
    lost at the end freezes the predictions at an earlier time."""
    from types import SimpleNamespace

    from otpviz.evaluation.recordings import EvalSink
    from otpviz.types import HandObservation, TrackStatus

    sink = EvalSink(["paper"], transfer_time=0.9)
    frozen = PredictionStep(t=0.1, phase=Phase.IDLE)
    for k in range(10):
        obs = HandObservation(k / 10, k, TrackStatus.LOST if k > 1 else TrackStatus.TRACKING)
        sink.on_frame(SimpleNamespace(observation=obs, hand_visible=None, truth=None, chest_truth=None,
                                      steps={"paper": frozen}))
    assert sink.span_s == (0.0, 0.9) and sink.frames == 10 and sink.lost == 8


def test_the_tracking_figures_count_a_hidden_hand_reported_tracked_and_a_reach_tracked_off_the_hand():
    """hidden_frames: the sidecar says the hand cannot be seen; hidden_tracked_frames: of those,
    reported tracked; reach_wrong_frames: tracked in the last second more than 15 cm from the hand;
    reported_hidden_frames: the tracker said HIDDEN (counted apart from tracked and lost, and
    left out of the errors, as from the predictors' input)."""
    from otpviz.evaluation.recordings import EvalSink
    from otpviz.session import SessionFrame
    from otpviz.types import HandObservation, TrackStatus

    sink = EvalSink([], transfer_time=2.0)
    truth = np.array([0.0, 0.5, 1.0])
    T, L, H = TrackStatus.TRACKING, TrackStatus.LOST, TrackStatus.HIDDEN
    # (t, status, hand visible, tracked hand's offset from the truth in m)
    for t, status, visible, off in [(0.5, T, False, 0.0), (0.6, L, False, 0.0), (0.7, T, None, 0.0),
                                    (1.5, T, True, 0.2), (1.6, T, True, 0.1), (1.7, T, False, 0.3),
                                    (1.8, L, True, 0.0), (1.85, H, False, 0.5), (1.9, H, True, 0.4)]:
        pos = truth + [off, 0.0, 0.0]
        obs = HandObservation(t, int(t * 20), status, position_robot=None if status is L else pos)
        sink.on_frame(SessionFrame(0, None, obs, {}, truth=truth, hand_visible=visible))
    tr = sink.tracking()
    assert (tr["hidden_frames"], tr["hidden_tracked_frames"], tr["reach_wrong_frames"]) == (4, 2, 2)
    assert (tr["reported_hidden_frames"], tr["visible_reported_hidden_frames"], tr["lost_visible_frames"]) == (2, 1, 1)
    assert tr["reach_frames"] == 6 and tr["reach_error_p95_m"] < 0.31  # the hidden frames' 0.4 and 0.5 m are not errors
    assert np.isnan(sink.hand[-1]).all() and np.isnan(sink.hand[-2]).all() and not np.isnan(sink.hand[-4]).any()


def test_each_frame_is_judged_against_the_truth_as_eval_counts_it():
    """The viewer's truth lane and eval share one judgement of a frame: the hand hidden and
    reported tracked (within 15 cm of it or elsewhere) or not; the hand in view and not reported (lost or hidden); reported with
    the hand more or less than 15 cm off; nothing said where the sidecar knows neither the hand
    nor whether it can be seen."""
    from otpviz.evaluation.truth import HIDDEN, HIDDEN_NEAR, HIDDEN_TRACKED, MISSED, OFF_HAND, ON_HAND, verdict

    truth = np.array([0.2, 0.6, 1.1])
    off = truth + [0.0, 0.149, 0.0]
    # the hand hidden and reported tracked: near it (the part still in view) or on something else
    assert verdict(True, truth + [0.151, 0.0, 0.0], truth, False) == HIDDEN_TRACKED
    assert verdict(True, off, truth, False) == HIDDEN_NEAR and verdict(True, truth, truth, False) == HIDDEN_NEAR
    assert verdict(True, truth, None, False) == HIDDEN_TRACKED  # hidden, and nobody says where: not vouched for
    assert verdict(False, None, truth, False) == HIDDEN
    assert verdict(False, None, truth, True) == MISSED and verdict(False, truth, truth, True) == MISSED  # lost or reported hidden
    assert verdict(True, off, truth, True) == ON_HAND and verdict(True, off, truth, None) == ON_HAND
    assert verdict(True, truth + [0.0, 0.0, -0.151], truth, True) == OFF_HAND
    assert verdict(False, None, None, None) is None and verdict(True, truth, None, None) is None
    assert verdict(False, None, truth, None) is None  # lost, and nobody knows whether it could be seen


def test_eval_says_why_the_hand_in_view_was_not_tracked_and_how_each_hidden_but_tracked_run_began():
    """The in-view frames not reported are counted by the tracker's reason, its figures left out
    so that one cause counts once; the hidden-but-tracked frames by how their run began: an
    initialization or a re-anchoring onto something else, or a track kept on as the hand hid
    (from a frame on the hand or off it) or taken up after a ``hidden`` frame. Two recordings'
    counts pool, and eval's text lists them."""
    from otpviz.evaluation.recordings import EvalSink
    from otpviz.evaluation.report import format_table
    from otpviz.evaluation.runner import EvalResult
    from otpviz.evaluation.truth import INITIALIZED_ON_IT, KEPT_ON, REANCHORED_ON_IT, TAKEN_UP
    from otpviz.session import SessionFrame
    from otpviz.types import HandObservation, TrackStatus

    truth = np.array([0.0, 0.5, 1.0])
    T, INIT, L, H = TrackStatus.TRACKING, TrackStatus.INITIALIZED, TrackStatus.LOST, TrackStatus.HIDDEN
    x = np.array([1.0, 0.0, 0.0])

    def sink_of(frames, off_m=0.3):  # the track is off_m from the hand while it is hidden
        sink = EvalSink([], transfer_time=5.0)
        for k, (status, visible, events, reason) in enumerate(frames):
            obs = HandObservation(k / 30, k, status, position_robot=None if status is L else truth + off_m * x * (not visible),
                                  events=events, reason=reason)
            sink.on_frame(SessionFrame(k, None, obs, {}, truth=truth, hand_visible=visible))
        return sink

    one = sink_of([(T, True, (), ""), (L, True, ("track_lost",), "hand region has only 12 points"),
                   (L, True, (), "hand region has only 7 points"), (INIT, False, ("reinitialized",), ""),  # on the other hand
                   (T, False, (), ""), (L, False, (), "no arm"), (INIT, False, ("reanchored",), ""),
                   (T, True, (), ""), (T, False, (), ""), (T, False, (), ""),  # kept on as the hand hid
                   (H, True, (), "the hand runs into the image's edge: part of it, or all, is out of view"),
                   (T, False, (), "")])  # taken up after the hidden frame
    tr = one.tracking()
    assert tr["visible_missed_reasons"] == {"hand region has only # points": 2,
                                            "the hand runs into the image's edge: part of it, or all, is out of view": 1}
    assert tr["hidden_tracked_starts"] == {INITIALIZED_ON_IT: 2, KEPT_ON: 2, REANCHORED_ON_IT: 1, TAKEN_UP: 1}
    assert sum(tr["hidden_tracked_starts"].values()) == tr["hidden_tracked_frames"] == 6
    assert tr["hidden_tracked_near_frames"] == 0  # all 0.3 m off
    assert sum(tr["visible_missed_reasons"].values()) == tr["lost_visible_frames"] + tr["visible_reported_hidden_frames"]

    # a new recording starts fresh: its first hidden-but-tracked frame begins a run of its own
    other = sink_of([(T, False, (), ""), (L, True, (), "hand jumped 0.41 m in 33 ms (12.4 m/s)")], off_m=0.1)
    one.merge(other)
    pooled = one.tracking()
    assert pooled["hidden_tracked_starts"][TAKEN_UP] == 2
    assert pooled["visible_missed_reasons"]["hand jumped # m in # ms (# m/s)"] == 1
    assert pooled["hidden_tracked_near_frames"] == 1 and pooled["hidden_tracked_frames"] == 7  # the other's is on the hand
    text = format_table(EvalResult([], {}, {}, tracking=pooled | {"recordings": {}}))
    assert "     2  hand region has only # points" in text and "2 initialized on what it tracks" in text
    assert "7 reported tracked: 1 within 15 cm of the hand" in text


@pytest.mark.slow
def test_eval_of_two_folders_reports_each_apart_as_it_scores_alone(tmp_path, otpviz):
    """Walk-by and hesitant motions (dev, dev-variation) are reported apart as well as pooled:
    each folder's figures in the JSON's by_folder are what eval of that folder alone gives."""
    for name, seed in (("walk", 1), ("hesitant", 2)):
        assert otpviz("synth-motions", "-o", tmp_path / name, "-n", "6", "--seed", seed).returncode == 0
    for f in (tmp_path / "hesitant").iterdir():  # names of their own, as dev's and dev-variation's are
        f.rename(f.with_name("h" + f.name))
    both = otpviz("eval", tmp_path / "walk", tmp_path / "hesitant", "-c", "paper", "-c", "fix", "--json", "-")
    assert both.returncode == 0, both.stderr
    pooled = json.loads(both.stdout)
    assert set(pooled["by_folder"]) == {"walk", "hesitant"} and pooled["n_motions"] == 12
    for name in ("walk", "hesitant"):
        alone = json.loads(otpviz("eval", tmp_path / name, "-c", "paper", "-c", "fix", "--json", "-").stdout)
        assert "by_folder" not in alone
        assert pooled["by_folder"][name] == {"n_motions": alone["n_motions"], "configs": alone["configs"]}
    table = otpviz("eval", tmp_path / "walk", tmp_path / "hesitant", "-c", "paper").stdout
    assert "walk: 6 of them" in table and "hesitant: 6 of them" in table
    # the Markdown and the dashboard give a table per folder, with the figures of the folder alone
    md, dash = tmp_path / "r.md", tmp_path / "d.rrd"
    assert otpviz("eval", tmp_path / "walk", tmp_path / "hesitant", "-c", "paper", "--markdown", md, "--rrd", dash).returncode == 0
    hesitant = pooled["by_folder"]["hesitant"]["configs"]["paper"]
    row = f"| `paper` | {100 * hesitant['coarse_box']['all']:.0f} | {100 * hesitant['end_10cm']:.0f} / {100 * hesitant['end_15cm']:.0f} |"
    for text in (md.read_text(), str([c.to_record_batch().to_pylist() for c in chunks_by_path(dash)["/folders"]])):
        assert "`walk`: 6 motions" in text and "`hesitant`: 6 motions" in text
        assert row in text.split("`hesitant`")[1]
