"""Training ``learned`` (``otpviz fit``): the fits' math in closed form, the training rows, the
command on real dev motions, and that its models are what a stored reference says."""

from pathlib import Path

import numpy as np
import pytest

from otpviz.prediction.learned import FEATURE_NAMES, LEARNED_WEIGHTS
from otpviz.training.models import fit_spread, fit_trees
from otpviz.training.samples import NOISY_COPIES, frames, turned


def test_boosting_recovers_a_step_and_a_sum_of_steps():
    """Features on a grid of 0.1, y = a step in feature 3 on axis 0 and steps in features 1 and 5
    summed on axis 2, each between two grid values: the first tree splits feature 3 between 0.4
    and 0.5, and 200 trees fit y exactly (each takes 0.1 of what is left: 0.9^200 of it stays).
    (Off a grid a bin straddles the step, and its points bias their leaves by a centimetre or two.)"""
    rng = np.random.default_rng(0)
    x = rng.integers(0, 10, (4000, len(FEATURE_NAMES))) / 10.0
    y = np.column_stack([0.3 * (x[:, 3] > 0.45), np.zeros(len(x)), 0.2 * (x[:, 1] > 0.25) - 0.1 * (x[:, 5] > 0.65)])
    trees = fit_trees(x, y)
    assert trees.feature[0, 0] == 3 and 0.4 <= trees.threshold[0, 0] < 0.5
    np.testing.assert_allclose([trees(xi) for xi in x[:500]], y[:500], atol=1e-6)


def test_a_turned_training_copy_is_the_same_handover_from_another_direction():
    """Closed form: a quarter turn about the vertical through the robot takes robot + (0, d, z)
    to robot + (-d, 0, z); every point keeps its height and its distance to the robot, and the
    reference OTP turns with the hand, so OTP - hand keeps its length."""
    from otpviz.evaluation.datasets import Motion

    robot = np.array([0.2, -0.1, 1.1])
    rng = np.random.default_rng(3)
    hand, chest = rng.uniform(-2, 2, (10, 3)), rng.uniform(-2, 2, (10, 3))
    m = Motion(name="m_0", t=np.arange(10) / 30, hand=hand, robot_position=robot, human_position=robot + [0.0, 2.0, 0.2],
               reference_otp=robot + [0.0, 0.6, -0.1], transfer_time=0.3, chest=chest)
    q = turned(m, np.pi / 2)
    np.testing.assert_allclose(q.reference_otp, robot + [-0.6, 0.0, -0.1], atol=1e-12)
    np.testing.assert_allclose(q.human_position, robot + [-2.0, 0.0, 0.2], atol=1e-12)
    for a, b in ((q.hand, hand), (q.chest, chest)):
        np.testing.assert_allclose(a[:, 2], b[:, 2], atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(a - robot, axis=1), np.linalg.norm(b - robot, axis=1), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q.reference_otp - q.hand, axis=1),
                               np.linalg.norm(m.reference_otp - hand, axis=1), atol=1e-12)
    np.testing.assert_array_equal(q.t, m.t)
    assert q.transfer_time == m.transfer_time and q.robot_position is m.robot_position


def test_a_tracked_render_is_a_training_copy_fed_as_the_predictor_feeds_its_chest():
    """A tracked render's frames follow the motion's simulated copies. Its chest is what a
    predictor uses: the initial position before the body track gives one, the last one while it
    is lost (NaN rows)."""
    from otpviz.evaluation.datasets import Motion

    robot, human = np.array([0.0, 0.0, 1.1]), np.array([0.0, 1.52, 1.3])
    t = np.arange(8) / 30
    hand = np.column_stack([np.linspace(0.0, 0.2, 8), np.full(8, 1.0), np.full(8, 1.0)])
    chest = np.full((8, 3), np.nan)
    chest[2:5], chest[6:] = [0.0, 1.5, 1.3], [0.0, 1.45, 1.3]
    motion = Motion(name="m_0", t=t, hand=hand, robot_position=robot, human_position=human, reference_otp=[0.0, 0.6, 1.0],
                    transfer_time=0.2, chest=np.tile(human, (8, 1)))
    render = Motion(name="m_0", t=t, hand=hand + [0.0, 0.0, 0.01], robot_position=robot, human_position=human,
                    reference_otp=np.array([0.0, 0.6, 1.02]), transfer_time=0.2, chest=chest)
    rows = [(m, float(tt), x.vector(robot), h) for _, copy, m, tt, x, h in frames([motion], 0, tracked={"m_0": [render]})
            if copy == 1 + NOISY_COPIES]
    assert [r[0] for r in rows] == [render] * 8 and [r[1] for r in rows] == list(t)
    expected = [human, human, *[[0.0, 1.5, 1.3]] * 4, *[[0.0, 1.45, 1.3]] * 2]
    np.testing.assert_allclose([r[2][3:6] for r in rows], np.array(expected) - robot, atol=1e-12)  # chest - robot
    np.testing.assert_allclose([r[3] for r in rows], render.hand, atol=1e-12)
    # without renders the copies are the motion's alone
    assert {copy for _, copy, *_ in frames([motion], 0)} == set(range(1 + NOISY_COPIES))


def test_the_spread_fit_recovers_gaussian_errors_in_closed_form():
    """Errors N(0, s) per axis, s = base[mode] + gain * ensemble std: the fit's sigma is the
    median of |N(0, s)|, 0.6745 s, and the 90 % factor chi_3's 90 % point over it,
    sqrt(6.2514) / 0.6745 = 3.707."""
    rng = np.random.default_rng(0)
    n = 200_000
    base = np.array([[0.05, 0.04, 0.02], [0.20, 0.10, 0.06], [0.01, 0.03, 0.01]])
    gain = np.array([1.5, 0.5, 0.0])
    mode = rng.integers(0, 3, n)
    std = np.where((mode == 0)[:, None], rng.uniform(0.0, 0.05, (n, 3)), 0.0)
    err = rng.normal(0.0, 1.0, (n, 3)) * (base[mode] + gain * std)
    spread = fit_spread(err, mode, std)
    np.testing.assert_allclose(spread.sigma_m[:3], 0.6745 * base, rtol=0.03)
    np.testing.assert_allclose(spread.sigma_m[3], 0.6745 * gain, atol=0.05)
    assert spread.scale_90 == pytest.approx(np.sqrt(6.2514) / 0.6745, rel=0.02)


# -- otpviz fit, the command ----------------------------------------------------------------------

#: the reference run: ``otpviz fit`` on dev motions 0-29 (28 valid) from the files alone, 5 epochs;
#: its ``learned`` is replayed on dev 250-259, which it never saw
REFERENCE = Path(__file__).with_name("data") / "fit_reference.npz"
SUBSET, REPLAYED = range(30), range(250, 260)
#: Training noise measured on this reference run (max |OTP difference| over every replayed step):
#: 1 or 2 OpenBLAS threads: 0 (bit for bit); OPENBLAS_CORETYPE=Sandybridge or Prescott against the
#: auto-detected kernels: 1.25 mm (the networks agree to 1e-12, but features that differ in the
#: last bit move a sample across a tree's quantile edge, and a tree splits elsewhere); a clean
#: Debian 12 (fresh_machine.sh, the same CPU): 0. Real changes: one epoch more, 17 mm; another
#: seed, 138 mm. 5 mm is four times the noise and a third of the smallest real change.
TOLERANCE_M = 0.005


def _replay(weights: Path, dataset: Path) -> np.ndarray:
    """``learned`` with these weights on the REPLAYED motions: the integrated OTP (m) of every
    step, NaN before the first, stacked."""
    from dataclasses import replace

    from otpviz.evaluation.datasets import load_motion
    from otpviz.prediction.learned import LearnedConfig, LearnedPredictor

    cfg, rows = replace(LearnedConfig(), weights_file=str(weights)), []
    for i in REPLAYED:
        m = load_motion(dataset / f"motion_normal_{i}.csv")
        p = LearnedPredictor(cfg, m.robot_position, m.human_position)
        for k, t in enumerate(m.t):
            s = p.update(float(t), m.hand[k], m.chest[k])
            rows.append(np.full(3, np.nan) if s.integrated is None else s.integrated)
    return np.array(rows)


@pytest.mark.slow
def test_fit_on_a_subset_reproduces_the_stored_reference_within_training_noise(dev_set, tmp_path, otpviz):
    """The training command end to end, and what a user needs of it: models whose predictions
    are the reference's within TOLERANCE_M (how it was chosen: above), and a weights file that
    says what trained it. Regenerate the reference with OTPVIZ_WRITE_FIT_REFERENCE=1."""
    import json
    import os

    from otpviz.prediction.learned import provenance

    out = tmp_path / "w.npz"
    proc = otpviz("fit", *(dev_set / f"motion_normal_{i}.csv" for i in SUBSET), "--no-renders", "--epochs", "5", "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "5-fold cross-validation:" in proc.stdout and f"wrote {out}" in proc.stdout
    got = _replay(out, dev_set)
    if os.environ.get("OTPVIZ_WRITE_FIT_REFERENCE") == "1":
        REFERENCE.parent.mkdir(exist_ok=True)
        np.savez_compressed(REFERENCE, integrated=got)
        pytest.skip(f"wrote {REFERENCE}")
    expected = np.load(REFERENCE)["integrated"]
    np.testing.assert_array_equal(np.isnan(got), np.isnan(expected))  # the same steps predict
    deviation = float(np.nanmax(np.abs(got - expected)))
    print(f"largest deviation from the reference: {1000 * deviation:.3f} mm")
    assert deviation <= TOLERANCE_M
    # the tolerance tells models apart: the shipped ones, trained on far more, predict centimetres away
    assert np.nanmax(np.abs(_replay(LEARNED_WEIGHTS, dev_set) - expected)) > 10 * TOLERANCE_M
    prov = provenance(out)
    assert prov["settings"] == {"epochs": 5, "seed": 0, "renders": False, "hold_out": 0, "folds": 5}
    assert len(prov["trained_motions"]) == 28 and set(prov["trained_motions"]) <= {f"motion_normal_{i}" for i in SUBSET}
    assert prov["held_out"] is None and prov["cv_by_folder"] is None and json.loads(json.dumps(prov)) == prov
    assert all(0 <= v <= 100 for v in prov["cv"]["end_10/15cm"])


@pytest.mark.slow
def test_fit_refuses_bad_input_in_one_line_and_writes_nothing(tmp_path, otpviz, one_line_error):
    import json

    from conftest import write_motions

    good = write_motions(tmp_path / "good", 12, seed=1)
    (tmp_path / "empty").mkdir()
    invalid = write_motions(tmp_path / "invalid", 12, seed=2)
    for sidecar in invalid.glob("*.json"):
        sidecar.write_text(json.dumps(dict(json.loads(sidecar.read_text()), valid=False)))
    out = tmp_path / "w.npz"
    skeleton = good / "static_0_skeleton.npz"
    skeleton.write_bytes(b"an input")
    cases = [
        (["fit", tmp_path / "empty", "-o", out], ["empty", "no motions"]),
        (["fit", invalid, "--no-renders", "-o", out], ["0 valid motions", "at least 10"]),
        (["fit", good, "-o", out], ["_skeleton.npz: no skeleton to render", "--no-renders"]),
        (["fit", good, "--no-renders", "-o", tmp_path / "w.rrd"], ["w.rrd", ".npz"]),
        (["fit", good, "--no-renders", "--epochs", "0", "-o", out], ["--epochs", "1..10000"]),
        (["fit", good, "--no-renders", "--hold-out", "12", "-o", out], ["--hold-out 12", "0..11"]),
        (["fit", good, "--no-renders", "-o", skeleton, "--force"], ["is an input"]),
        (["fit", good, "--no-renders", "--hesitant", tmp_path / "nowhere", "-o", out], ["nowhere", "no such file"]),
        (["fit", invalid, "--no-renders", "--hesitant", good, "-o", out], ["static_0: two motions of this name"]),
    ]
    for args, fragments in cases:
        one_line_error(otpviz(*args), *fragments)
        assert not out.exists() and not list(tmp_path.glob("*.npz")) and not list(tmp_path.glob(".*"))
    assert skeleton.read_bytes() == b"an input"
    out.write_bytes(b"mine")
    one_line_error(otpviz("fit", good, "--no-renders", "-o", out), "exists", "--force")
    assert out.read_bytes() == b"mine"


@pytest.mark.slow
def test_fit_holds_out_the_last_motions_and_eval_counts_what_it_trained_on(tmp_path, otpviz):
    """12 synthetic handovers, the last 2 held out: the weights list the 10 trained on, and eval
    with them counts 10 of the 12 as fitted on (plus none of extended's dev motions)."""
    import json

    from conftest import write_motions
    from otpviz.prediction.learned import provenance

    data = write_motions(tmp_path / "m", 12, seed=3)
    out = tmp_path / "w.npz"
    proc = otpviz("fit", data, "--no-renders", "--epochs", "2", "--hold-out", "2", "--seed", "7", "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "training on 10 motions, 2 held out" in proc.stderr and "held out (2):" in proc.stdout
    prov = provenance(out)
    assert prov["trained_motions"] == [f"static_{i}" for i in sorted(range(10), key=str)]
    assert prov["held_out_motions"] == ["static_10", "static_11"] and prov["seed"] == 7 and prov["held_out"] is not None
    js = tmp_path / "e.json"
    proc = otpviz("eval", data, "-c", f"learned:weights_file={out}", "--json", js)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(js.read_text())["trained_on"] == {f"learned:weights_file={out}": 10}


@pytest.mark.slow
def test_fit_trains_hesitant_models_on_both_and_holds_out_walk_by_motions_only(tmp_path, otpviz):
    """12 walk-by and 10 hesitant motions, 2 held out: the held-out ones are DATA's last two, the
    hesitant ones are all trained on, and the weights carry a second set of models whose linear
    prior is the least-squares fit on all 20 trained-on motions; the figures are by folder."""
    from dataclasses import replace

    from conftest import write_motions
    from otpviz.evaluation.datasets import find_motion_files, load_motion, save_motion
    from otpviz.evaluation.synthetic import static_handover_set
    from otpviz.prediction.extended import ExtendedConfig
    from otpviz.prediction.learned import load_weights, provenance
    from otpviz.training.linear_prior import fit_linear_prior

    walk_by = write_motions(tmp_path / "walk-by", 12, seed=3)
    hesitant = tmp_path / "hesitant"
    for m in static_handover_set(10, seed=4):
        save_motion(replace(m, name=f"pause_{m.name}"), hesitant)
    out = tmp_path / "w.npz"
    proc = otpviz("fit", walk_by, "--hesitant", hesitant, "--no-renders", "--epochs", "2", "--hold-out", "2", "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "training on 20 motions (10 hesitant), 2 held out" in proc.stderr
    assert "of which walk-by:" in proc.stdout and "of which hesitant:" in proc.stdout
    prov = provenance(out)
    assert prov["held_out_motions"] == ["static_10", "static_11"] and len(prov["trained_motions"]) == 20
    assert set(prov["cv_by_folder"]) == {"walk-by", "hesitant"} and "on all 20 motions" in prov["hesitant_models"]
    trained = [load_motion(p) for p in find_motion_files([walk_by, hesitant]) if p.stem in prov["trained_motions"]]
    models = load_weights(out).hesitant
    np.testing.assert_allclose(models.walking_weights, fit_linear_prior(trained, ExtendedConfig()), atol=1e-12)
    assert models.trees is not None and models.mlp.mean.shape == (len(FEATURE_NAMES),)
    # without --hesitant the weights have none
    proc = otpviz("fit", walk_by, "--no-renders", "--epochs", "2", "--hold-out", "2", "-o", out, "--force")
    assert proc.returncode == 0, proc.stderr
    assert load_weights(out).hesitant is None and provenance(out)["hesitant_models"] is None
