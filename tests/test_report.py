"""An .rrd that otpviz wrote is a source: export -> the report re-run (export, eval) -> the same
tracking and predictions, from the file alone, moved away from its recording and sidecar."""

import json
import shutil

import numpy as np
import pytest
from conftest import BUNDLED
from rrd_read import chunks_by_path, column

CONFIGS = ("-c", "paper", "-c", "learned")
COMPARED = ("/world/hand/position", "/world/body/chest", "/world/otp/paper/integrated", "/world/otp/learned/integrated",
            "/world/otp/learned/static", "/world/otp/learned/dynamic")


def _per_frame(path, entity, component="Points3D:positions"):
    frames, values = column(chunks_by_path(path).get(entity, []), component)
    return {int(f): v for f, v in zip(frames, values)}


@pytest.fixture(scope="module")
def report(tmp_path_factory, request):
    """The bundled recording exported with two configurations, then moved to a folder of its own."""
    from conftest import _otpviz

    made = tmp_path_factory.mktemp("made") / "report.rrd"
    proc = _otpviz("export", BUNDLED, *CONFIGS, "-o", made)
    assert proc.returncode == 0, proc.stderr
    away = tmp_path_factory.mktemp("elsewhere") / "bug_1234.rrd"
    shutil.move(made, away)
    return away


@pytest.mark.slow
def test_a_report_re_run_tracks_and_predicts_what_the_report_holds(report, tmp_path, otpviz):
    rerun = tmp_path / "rerun.rrd"
    proc = otpviz("export", report, *CONFIGS, "-o", rerun)
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr  # every frame's depth is in the report: nothing to say
    n = json.loads(BUNDLED.with_suffix(".json").read_text())["n_frames"]
    for entity in COMPARED:
        got, expected = _per_frame(rerun, entity), _per_frame(report, entity)
        assert sorted(got) == sorted(expected) and len(expected) > 0.8 * n, entity
        for frame, value in expected.items():
            np.testing.assert_array_equal(got[frame], value, err_msg=f"{entity} at frame {frame}")
    # the re-run is itself a report, of the same frames and sidecar
    again = _per_frame(rerun, "/world/camera/depth", "EncodedDepthImage:blob")
    assert sorted(again) == list(range(n))


@pytest.mark.slow
def test_eval_of_a_report_equals_eval_of_its_recording(report, otpviz):
    def figures(path):
        proc = otpviz("eval", path, *CONFIGS, "--json", "-")
        assert proc.returncode == 0, proc.stderr
        return dict(_flat(json.loads(proc.stdout.replace(path.stem, "NAME"))))

    from_recording, from_report = figures(BUNDLED), figures(report)
    timing = {k for k in from_recording if "delay_ms" in k}  # the machine's speed, not the data's
    differing = {k for k in from_recording.keys() | from_report.keys() - timing if from_recording.get(k) != from_report.get(k)}
    assert not differing - timing, sorted(differing - timing)[:10]
    assert from_recording["tracking/frames"] > 0 and len(from_recording) > 100


def _flat(tree, prefix=""):
    """(path, leaf) of every leaf of a JSON tree."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _flat(v, f"{prefix}{k}/")
    else:
        yield prefix.rstrip("/"), tree


@pytest.mark.slow
def test_a_thinned_report_says_what_it_lacks_and_runs_on_what_it_has(tmp_path, otpviz):
    thin, rerun = tmp_path / "thin.rrd", tmp_path / "rerun.rrd"
    assert otpviz("export", BUNDLED, "--every", "3", "-o", thin).returncode == 0
    proc = otpviz("export", thin, "-o", rerun)
    assert proc.returncode == 0, proc.stderr
    n = json.loads(BUNDLED.with_suffix(".json").read_text())["n_frames"]
    depth = (n + 2) // 3
    assert f"depth for {depth} of the {n} frames it logged (--every 3)" in proc.stderr
    assert len(_per_frame(rerun, "/plots/delay_ms", "Scalars:scalars")) == depth


@pytest.mark.slow
def test_what_is_not_a_report_is_refused_in_one_line(report, tmp_path, otpviz, one_line_error):
    # an eval dashboard: an .rrd of otpviz's, but not of a run
    dashboard = tmp_path / "dash.rrd"
    assert otpviz("eval", BUNDLED, "--rrd", dashboard).returncode == 0
    one_line_error(otpviz("export", dashboard, "-o", tmp_path / "a.rrd"), "dash.rrd", "can re-run")
    one_line_error(otpviz("eval", dashboard), "dash.rrd", "can re-run")
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(report.read_bytes()[: report.stat().st_size // 2])
    one_line_error(otpviz("export", cut, "-o", tmp_path / "b.rrd"), "cut.rrd")
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not an rrd at all")
    one_line_error(otpviz("replay", junk, "--save", tmp_path / "c.rrd"), "junk.rrd")
    one_line_error(otpviz("export", report, "-o", report, "--force"), "bug_1234.rrd")
    assert not list(tmp_path.glob("[abc].rrd"))


@pytest.mark.slow
def test_a_re_run_with_an_override_keeps_the_reports_predictions_beside_its_own(report, tmp_path, otpviz):
    import rerun as rr

    rerun = tmp_path / "override.rrd"
    assert otpviz("export", report, "-c", "paper:peak_drop_ratio=0.7", "-o", rerun).returncode == 0
    mine, theirs = (rr.escape_entity_path_part(n) for n in ("paper:peak_drop_ratio=0.7", "paper (report)"))
    chunks = chunks_by_path(rerun)
    for config in ("paper", "learned"):
        beside = rr.escape_entity_path_part(f"{config} (report)")
        for entity in ("integrated", "static"):
            copied = _per_frame(rerun, f"/world/otp/{beside}/{entity}")
            original = _per_frame(report, f"/world/otp/{config}/{entity}")
            assert copied.keys() == original.keys() and len(copied) > 20
            assert all(np.array_equal(copied[f], v) for f, v in original.items())
        assert f"/plots/error/{beside}" in chunks
    assert f"/world/otp/{mine}/integrated" in chunks and f"/plots/error/{theirs}" in chunks
    from test_viewer import view_names  # the layout has an error tab for each

    assert {"|error| paper:peak_drop_ratio=0.7 (m)", "|error| paper (report) (m)", "|error| learned (report) (m)"} <= set(view_names(rerun))
