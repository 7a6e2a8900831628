"""No input is ever lost or changed, absurd values are refused in one line, a failed run leaves
nothing behind, signals stop every child: the command line as a careless user drives it."""

import hashlib
import json
import shutil
import signal
import socket
import subprocess
import sys

import numpy as np
import pytest
from conftest import BUNDLED, ENV, wait_until, write_motions


pytestmark = pytest.mark.slow


@pytest.fixture()
def motions(tmp_path):
    return write_motions(tmp_path / "motions", 2, seed=1)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A copy of the bundled recording and its sidecar (2.9 s)."""
    folder = tmp_path_factory.mktemp("rec")
    for f in (BUNDLED, BUNDLED.with_suffix(".json")):
        shutil.copy(f, folder / f.name)
    return folder / BUNDLED.name


def digest(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def test_an_output_never_resolves_to_an_input(otpviz, one_line_error, motions, recording, tmp_path):
    before = digest(motions)
    csv, side = motions / "static_0.csv", motions / "static_0.json"
    one_line_error(otpviz("eval", csv, "--csv", csv, "--force"), "is an input")
    one_line_error(otpviz("eval", csv, "--json", side, "--force"), "is an input")
    one_line_error(otpviz("eval", motions, "--json", motions / "static_1_chest.csv", "--force"), "is an input")
    (tmp_path / "link.json").symlink_to(side)
    one_line_error(otpviz("eval", csv, "--json", tmp_path / "link.json", "--force"), "is an input")
    one_line_error(otpviz("eval", csv, "--json", tmp_path / "o.json", "--csv", tmp_path / "." / "o.json"),
                   "another output")
    assert not (tmp_path / "o.json").exists()
    assert digest(motions) == before
    rec_before = digest(recording.parent)
    one_line_error(otpviz("annotate", recording.with_suffix(".json"), "--otp", "0,0.5,1", "--transfer-time", "1",
                          "--human", "0,1,1.3", "--force"), "is an input")
    one_line_error(otpviz("export", recording, "-o", recording.with_suffix(".json"), "--force"), ".rrd")
    assert digest(recording.parent) == rec_before
    text = tmp_path / "text.db3"
    text.write_text("not a recording")
    one_line_error(otpviz("annotate", text, "--otp", "0,0.5,1", "--transfer-time", "1", "--human", "0,1,1.3"),
                   "text.db3")
    assert not text.with_suffix(".json").exists()


def test_absurd_values_are_refused(otpviz, one_line_error, motions, recording, tmp_path):
    side = json.loads((motions / "static_0.json").read_text())
    for key, value, fragment in (("transfer_time", 1e308, "outside the data"), ("robot_position", [1e300, 0, 0], "m from"),
                                 ("reference_otp", [0, 50, 1], "m from the robot")):
        (motions / "static_0.json").write_text(json.dumps(dict(side, **{key: value})))
        one_line_error(otpviz("eval", motions / "static_0.csv"), "static_0.json", fragment)
    args = ("--otp", "0,0.5,1", "--human", "0,1,1.3")
    one_line_error(otpviz("annotate", recording, *args, "--transfer-time", "50", "--force"), "outside", "--transfer-time")
    one_line_error(otpviz("annotate", recording, *args, "--transfer-time", "1e308", "--force"), "--transfer-time")
    one_line_error(otpviz("annotate", recording, *args, "--transfer-time", "1", "--tilt", "1000", "--force"), "--tilt")
    one_line_error(otpviz("synth", "--scenario", "standing", "-o", tmp_path / "s.db3", "--fps", "7"), "--fps", "7")
    one_line_error(otpviz("synth", "--scenario", "standing", "-o", tmp_path / "s.db3", "--seed", "-1"), "--seed", "-1")
    one_line_error(otpviz("synth-motions", "-o", tmp_path / "m", "--seed", "-1"), "--seed")
    one_line_error(otpviz("live", "--fps", "-1", "--save", tmp_path / "l.rrd"), "--fps")
    one_line_error(otpviz("live", "--tilt", "1000", "--save", tmp_path / "l.rrd"), "--tilt")
    one_line_error(otpviz("replay", recording, "--web", "--save", tmp_path / "r.rrd"), "--web", "--save")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["motions"]  # nothing was written


def test_a_failed_run_leaves_no_file(otpviz, one_line_error, tmp_path):
    bad = tmp_path / "bad.db3"
    bad.write_bytes(b"\0" * 1000)
    one_line_error(otpviz("replay", bad, "--save", tmp_path / "out.rrd"), "bad.db3")
    one_line_error(otpviz("export", bad, "-o", tmp_path / "out.rrd"), "bad.db3")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.db3"]
    header_only = tmp_path / "h.csv"
    header_only.write_text("t,x,y,z\n")
    (tmp_path / "h.json").write_text(json.dumps({"robot_position": [0, 0, 1], "human_initial_position": [0, 1, 1],
                                                "reference_otp": [0, 0.5, 1], "transfer_time": 0.5}))
    one_line_error(otpviz("eval", header_only), "h.csv")  # one line: no numpy warnings before it


def test_a_skipped_motion_is_named(otpviz, motions):
    side = json.loads((motions / "static_1.json").read_text())
    (motions / "static_1.json").write_text(json.dumps(dict(side, valid=False)))
    proc = otpviz("eval", motions)
    assert proc.returncode == 0 and "skipped as invalid: static_1" in proc.stderr


def test_every_command_leaves_read_only_inputs_unchanged(otpviz, motions, recording, tmp_path):
    inputs = tmp_path / "inputs"
    shutil.copytree(motions, inputs)
    for f in (recording, recording.with_suffix(".json")):
        shutil.copy(f, inputs / f.name)
    for f in inputs.iterdir():
        f.chmod(0o444)
    before = digest(inputs)
    out = tmp_path / "out"
    out.mkdir()
    rec = inputs / recording.name
    for args in (("eval", inputs / "static_0.csv", "--json", out / "e.json", "--csv", out / "e.csv"),
                 ("eval", rec, "--json", out / "r.json"),
                 ("export", rec, "-o", out / "x.rrd"),
                 ("replay", rec, "--save", out / "y.rrd"),
                 ("annotate", rec, "--otp", "0,0.5,1", "--transfer-time", "1", "--human", "0,1,1.3"),
                 ("synth", "--scenario", "standing", "-o", inputs / "static_0.csv", "--force")):
        otpviz(*args)
    assert digest(inputs) == before
    assert {"e.json", "e.csv", "r.json", "x.rrd", "y.rrd"} <= {p.name for p in out.iterdir()}


def _port_open(port):
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_the_web_viewer_it_started(sig):
    proc = subprocess.Popen([sys.executable, "-m", "otpviz", "replay", str(BUNDLED), "--web"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        line = wait_until(lambda: proc.stdout.readline() or None, 120, "the web viewer's address")
        if "web viewer:" not in line:
            pytest.skip(f"the web viewer did not start here: {line.strip()}")
        done = wait_until(lambda: proc.stdout.readline() or None, 120, "the replay to finish")
        assert "keeps serving" in done, done
        grpc_port = int(line.split("rerun%2Bhttp://127.0.0.1:")[1].split("/")[0])
        web_port = int(line.split("http://127.0.0.1:")[1].split("/")[0])
        assert _port_open(grpc_port) and _port_open(web_port)
        proc.send_signal(sig)  # to otpviz alone, not its process group
        assert proc.wait(60) != 0, proc.stderr.read()
        wait_until(lambda: not _port_open(grpc_port) and not _port_open(web_port), 20, "the viewer to stop")
    finally:
        if proc.poll() is None:
            proc.kill()


def test_hypothesis_generated_inputs_never_end_in_a_traceback(tmp_path_factory):
    """Sidecars, motion CSVs and command-line numbers drawn at random: every run either scores
    or refuses in one line with exit 2; none crashes, hangs or changes its input."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st
    from typer.testing import CliRunner

    from otpviz.cli import app

    runner = CliRunner()
    number = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6))
    json_value = st.one_of(number, st.booleans(), st.none(), st.text(max_size=3))  # a number's place, misfilled
    vec = st.one_of(st.lists(number, min_size=3, max_size=3), st.lists(json_value, max_size=5), st.text(max_size=5))
    sidecar = st.fixed_dictionaries({"robot_position": vec, "human_initial_position": vec, "reference_otp": vec,
                                     "transfer_time": json_value},
                                    optional={"valid": json_value, "hand": json_value, "hard_failures": json_value})
    rows = st.lists(st.tuples(number, number, number, number), max_size=12)

    @settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(meta=sidecar, rows=rows, fps=st.integers(-5, 200), seed=st.integers(-5, 2**33), sorted_t=st.booleans())
    def check(meta, rows, fps, seed, sorted_t):
        folder = tmp_path_factory.mktemp("h")
        if sorted_t:
            rows = sorted(rows)
        (folder / "m.csv").write_text("t,x,y,z\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
        (folder / "m.json").write_text(json.dumps(meta))
        before = digest(folder)
        for args in (["eval", str(folder / "m.csv"), "-c", "paper", "-c", "extended"],
                     ["synth-motions", "-o", str(folder / "out"), "-n", "1", "--seed", str(seed)],
                     ["synth", "--scenario", "nope", "-o", str(folder / "s.db3"), "--fps", str(fps), "--seed", str(seed)]):
            result = runner.invoke(app, args)
            assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
            assert result.exit_code in (0, 2), (args, result.exit_code, result.output)
            if result.exit_code == 2:
                err = result.stderr.strip()
                assert len(err.splitlines()) == 1 and err.startswith("otpviz: error:"), err
        assert {k: v for k, v in digest(folder).items() if k in before} == before

    check()


def test_the_same_motion_at_any_frame_rate_gives_the_same_predictions():
    """No step assumes 30 fps: a static handover sampled at 15, 60 and 90 fps ends at the same
    OTP as at 30 fps, within what the sampling explains."""
    from dataclasses import replace

    from otpviz.evaluation.synthetic import StaticHandoverParams, static_handover
    from otpviz.evaluation.runner import predict_motion
    from otpviz.prediction.configs import resolve_configs

    ends = {}
    for fps in (15.0, 30.0, 60.0, 90.0):
        m = static_handover("m", replace(StaticHandoverParams(), noise_m=0.0, sway_m=0.0, fps=fps), seed=0)
        for cfg in resolve_configs(["paper", "extended"]):
            steps = predict_motion(m, cfg)
            last = [s for s in steps if s.integrated is not None][-1]
            ends[fps, cfg.name] = (last.integrated, next(s.t for s in steps if s.integrated is not None))
    for fps in (15.0, 60.0, 90.0):
        for name in ("paper", "extended"):
            (p, t0), (q, u0) = ends[fps, name], ends[30.0, name]
            assert np.linalg.norm(p - q) < 0.03, (fps, name)
            assert abs(t0 - u0) <= 2 / min(fps, 30.0), (fps, name)  # the start within a frame or two
