"""The command line as a user runs it: real processes, real files, one-line errors."""

import json

import pytest
from conftest import write_motions

pytestmark = pytest.mark.slow


@pytest.fixture()
def motions(tmp_path):
    return write_motions(tmp_path / "motions", 3, seed=4)


def test_list_configs(otpviz):
    proc = otpviz("eval", "--list-configs")
    assert proc.returncode == 0
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 10 and lines[-2].startswith("extended") and lines[-1].startswith("learned")
    assert lines[0].startswith("fix+lin+tf (= paper)")
    assert all(len(line.split(None, 1)) == 2 for line in lines)


def test_eval_writes_json_and_csv_and_refuses_to_overwrite(motions, tmp_path, otpviz, one_line_error):
    out_json, out_csv = tmp_path / "r.json", tmp_path / "r.csv"
    proc = otpviz("eval", motions, "--config", "all", "--json", out_json, "--csv", out_csv)
    assert proc.returncode == 0, proc.stderr
    assert "fix+lin+tf" in proc.stdout and "base" in proc.stdout and "3 motions" in proc.stdout
    data = json.loads(out_json.read_text())
    assert data["n_motions"] == 3 and len(data["configs"]) == 10
    rows = out_csv.read_text().strip().splitlines()
    assert len(rows) == 1 + 3 * 10
    before = out_json.read_text()
    proc = otpviz("eval", motions, "--json", out_json)
    one_line_error(proc, str(out_json), "--force")
    assert out_json.read_text() == before
    assert otpviz("eval", motions, "--json", out_json, "--force").returncode == 0
    assert json.loads(out_json.read_text())["configs"].keys() == {"paper"}


def test_eval_single_motion(motions, otpviz):
    proc = otpviz("eval", motions / "static_0.csv", "-c", "paper", "-c", "fix")
    assert proc.returncode == 0, proc.stderr
    assert "1 motion (0 skipped" in proc.stdout


def test_bad_inputs_are_one_line_errors(motions, tmp_path, otpviz, one_line_error):
    one_line_error(otpviz("eval", tmp_path / "nope.csv"), "nope.csv", "no such file")
    one_line_error(otpviz("eval", motions, "--config", "bogus"), "unknown config", "bogus")
    empty = tmp_path / "empty"
    empty.mkdir()
    one_line_error(otpviz("eval", empty), "empty", "no motions")
    bad = motions / "static_1.csv"
    bad.write_text("a,b,c,d\n0,0,0,0\n")
    one_line_error(otpviz("eval", bad), "static_1.csv", "bad header")
    bad.write_text("t,x,y,z\n0,0,0,0\n0.033,nan,1,1\n")
    one_line_error(otpviz("eval", bad), "static_1.csv", "NaN")
    side = motions / "static_2.json"
    meta = json.loads(side.read_text())
    del meta["reference_otp"]
    side.write_text(json.dumps(meta))
    one_line_error(otpviz("eval", motions / "static_2.csv"), "static_2.json", "reference_otp")
    one_line_error(otpviz("eval", motions, "--json", tmp_path / "no" / "dir" / "x.json"), "does not exist")


def test_synth_motions_refuses_to_overwrite(tmp_path, otpviz, one_line_error):
    out = tmp_path / "synth"
    assert otpviz("synth-motions", "-o", out, "-n", "2").returncode == 0
    first = (out / "static_0.csv").read_text()
    one_line_error(otpviz("synth-motions", "-o", out, "-n", "2", "--seed", "9"), "static_0.csv", "--force")
    assert (out / "static_0.csv").read_text() == first
    assert otpviz("synth-motions", "-o", out, "-n", "2", "--seed", "9", "--force").returncode == 0
    assert (out / "static_0.csv").read_text() != first
    one_line_error(otpviz("synth-motions", "-o", out, "-n", "0"), "--count")
