"""Bad input by its kind, each kind caught in one place: sidecar fields (type and range, for
every reader), motion rows (finite, near the robot), the paths of a run (resolved, each input
once, every output checked before any work), batches (the bad item named, the others scored),
interrupted runs (never in place of an existing output), and messages that say what is allowed."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
from conftest import BUNDLED, ENV, wait_until, write_motions

from otpviz.evaluation.datasets import load_motion
from otpviz.sidecars import DataError, check_fields

SIDECAR = {"robot_position": [0, 0, 1.1], "human_initial_position": [0, 1.2, 1.3], "reference_otp": [0, 0.5, 1.0],
           "transfer_time": 2.0}


@pytest.mark.parametrize("key, value, fragment", [
    ("valid", "no", "'valid' must be true or false"),
    ("valid", 1, "'valid' must be true or false"),
    ("transfer_time", "2.0", "'transfer_time' must be a finite number"),
    ("transfer_time", True, "'transfer_time' must be a finite number"),
    ("transfer_time", None, "'transfer_time' must be a finite number"),
    ("reference_otp", [True, 0.5, 1.0], "'reference_otp' must be a list of 3 finite numbers"),
    ("reference_otp", ["0", "0.5", "1"], "'reference_otp' must be a list of 3 finite numbers"),
    ("robot_position", [0, 0], "'robot_position' must be a list of 3 finite numbers"),
    ("hand", "both", "'hand' must be right, left or any"),
    ("hard_failures", "no_contact", "'hard_failures' must be a list of strings"),
    ("fps", "30", "'fps' must be a number > 0"),
    ("n_frames", -1, "'n_frames' must be a number > 0"),
    ("camera", {"position_m": [0, 0, 1]}, "'camera' must hold position_m and tilt_deg"),
    ("camera", {"position_m": [0, 0, 1], "tilt_deg": 95}, "'camera.tilt_deg' must be a number of degrees in (-90, 90)"),
    ("camera", {"position_m": [0, 0, 1], "tilt_deg": "10"}, "'camera.tilt_deg'"),
    ("camera", {"position_m": [0, 0, 1], "tilt_deg": 10, "yaw_deg": 400}, "'camera.yaw_deg'"),
    ("camera", {"position_m": [0, 50, 1], "tilt_deg": 10}, "'camera.position_m' [0.0, 50.0, 1.0] is more than 20 m"),
    ("hand_truth", [[0, 0, 0, 1], [0, 0, 0, 1]], "'hand_truth' must be rows of [t, x, y, z]"),
    ("hand_truth", [[0, 0, 0, "1"]], "'hand_truth' must be rows of [t, x, y, z]"),
    ("chest_truth", [[0, 0, 0]], "'chest_truth' must be rows of [t, x, y, z]"),
    ("hand_visible", [True], "'hand_visible' must be one true/false per hand_truth row"),
])
def test_every_sidecar_field_is_checked_for_type_and_range(key, value, fragment):
    with pytest.raises(DataError, match=f"^s.json: {_re(fragment)}"):
        check_fields(SIDECAR | {key: value}, "s.json")


def test_a_good_sidecar_passes_and_every_reader_checks_the_same_fields(tmp_path):
    from otpviz.sources.annotations import read_annotation

    assert check_fields(SIDECAR | {"valid": False, "hand": "left", "hard_failures": ["no_contact"]}, "s.json")
    folder = write_motions(tmp_path, 1, seed=0)
    side = json.loads((folder / "static_0.json").read_text())
    (folder / "static_0.json").write_text(json.dumps(side | {"valid": "no"}))
    with pytest.raises(DataError, match="'valid' must be true or false"):
        load_motion(folder / "static_0.csv")
    rec = tmp_path / "r.db3"
    shutil.copy(BUNDLED, rec)
    side = json.loads(BUNDLED.with_suffix(".json").read_text())
    rec.with_suffix(".json").write_text(json.dumps(side | {"valid": "no"}))
    with pytest.raises(DataError, match="'valid' must be true or false"):
        read_annotation(rec)


def test_a_motion_row_far_from_the_robot_is_refused_by_its_row(tmp_path):
    folder = write_motions(tmp_path, 1, seed=0)
    csv = folder / "static_0.csv"
    lines = csv.read_text().splitlines()
    t = lines[4].split(",")[0]
    lines[4] = f"{t},1e9,0,1"
    csv.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"static_0.csv: the hand in data row 4 is more than 20 m from the robot"):
        load_motion(csv)


def _re(text: str) -> str:
    import re

    return re.escape(text)


# -- the command line ------------------------------------------------------------------------


@pytest.fixture()
def motions(tmp_path):
    return write_motions(tmp_path / "m", 4, seed=2)


@pytest.mark.slow
def test_a_batch_scores_what_it_can_and_names_the_rest(otpviz, motions, tmp_path):
    bad = motions / "static_2.csv"
    lines = bad.read_text().splitlines()
    lines[5] = "nan,nan,nan,nan"
    bad.write_text("\n".join(lines) + "\n")
    side = json.loads((motions / "static_1.json").read_text())
    (motions / "static_1.json").write_text(json.dumps(side | {"valid": False, "hard_failures": ["no_sustained_contact"]}))
    (motions / "static_3_chest.csv").unlink()
    local = otpviz("eval", motions, motions / "static_0.csv", f"./{motions.relative_to(tmp_path)}", "--json", "-",
                   "--workers", "1", cwd=tmp_path)
    assert local.returncode == 1, local.stderr
    figures = json.loads(local.stdout)  # --json -: the JSON alone on stdout
    assert figures["n_motions"] == 2 and figures["skipped"] == {"static_1": "no_sustained_contact"}
    err = local.stderr
    assert "static_2.csv: non-finite value (NaN/inf) in data row 5" in err
    assert "2 motions named more than once" not in err and "4 motions named more than once" in err
    assert "1 motion without a <name>_chest.csv (static_3)" in err
    assert "skipped as invalid: static_1 (no_sustained_contact)" in err
    assert "Traceback" not in err
    cluster = otpviz("eval", motions, "--json", "-", "--workers", "2")  # the same on a cluster
    assert cluster.returncode == 1 and json.loads(cluster.stdout) == figures


@pytest.mark.slow
def test_one_unreadable_motion_is_one_line(otpviz, one_line_error, motions):
    (motions / "static_0.csv").write_text("t,x,y,z\n0,0,0,0\n0,0,0,0\n")
    one_line_error(otpviz("eval", motions / "static_0.csv"), "static_0.csv", "not strictly increasing")


@pytest.fixture()
def recording(tmp_path):
    folder = tmp_path / "rec"
    folder.mkdir()
    for f in (BUNDLED, BUNDLED.with_suffix(".json")):
        shutil.copy(f, folder / f.name)
    return folder / BUNDLED.name


def _edit_sidecar(recording, **changes):
    side = json.loads(recording.with_suffix(".json").read_text())
    recording.with_suffix(".json").write_text(json.dumps(side | changes))
    return side


@pytest.mark.slow
def test_recording_sidecars_are_checked_against_the_frames(otpviz, one_line_error, recording, tmp_path):
    side = _edit_sidecar(recording)
    _edit_sidecar(recording, hand_truth=side["hand_truth"][:10], hand_visible=side["hand_visible"][:10])
    one_line_error(otpviz("eval", recording), "standing_handover.json", "'hand_truth' has rows at 10 of the 88 frames")
    for bad in (-3, 1e12):
        _edit_sidecar(recording, hand_truth=side["hand_truth"], hand_visible=side["hand_visible"], transfer_time=bad)
        one_line_error(otpviz("export", recording, "-o", tmp_path / "x.rrd"), "'transfer_time'", "outside")
    assert not (tmp_path / "x.rrd").exists()
    _edit_sidecar(recording, transfer_time=side["transfer_time"])
    one_line_error(otpviz("export", recording, "-o", tmp_path / "x.rrd", "--from", "10"),
                   "--from 10 s is after the last frame", "0.00..2.90 s")
    done = otpviz("export", recording, "-o", tmp_path / "x.rrd", "--from", "1", "--to", "2")
    assert done.returncode == 0 and "31 of 88 frames, 30..60 at 1.00..2.00 s" in done.stdout, done.stdout


@pytest.mark.slow
def test_annotate_checks_what_it_writes_against_the_frames(otpviz, one_line_error, recording):
    recording.with_suffix(".json").unlink()
    args = ("--human", "0,1.2,1.3", "--force")
    one_line_error(otpviz("annotate", recording, "--otp", "100,0.5,1", "--transfer-time", "1", *args),
                   "'reference_otp'", "more than 20 m from the robot")
    one_line_error(otpviz("annotate", recording, "--otp", "0,0.5,1", "--transfer-time", "2.95", *args),
                   "outside", "0.000..2.900 s")
    assert not recording.with_suffix(".json").exists()
    assert otpviz("annotate", recording, "--otp", "0,0.5,1", "--transfer-time", "2.85", *args).returncode == 0


@pytest.mark.slow
def test_paths_are_checked_before_any_work(otpviz, one_line_error, motions, tmp_path):
    loop = tmp_path / "loop"
    loop.symlink_to(tmp_path / "loop2")
    (tmp_path / "loop2").symlink_to(loop)
    one_line_error(otpviz("eval", loop), "loop", "symbolic link that loops")
    one_line_error(otpviz("eval", motions, "--json", loop), "loop", "symbolic link that loops")
    one_line_error(otpviz("export", loop, "-o", tmp_path / "x.rrd"), "symbolic link that loops")
    long_name = "n" * 250 + ".json"
    one_line_error(otpviz("eval", motions, "--json", tmp_path / long_name), "a name of 255 bytes")
    one_line_error(otpviz("eval", motions, "--json", tmp_path / ("d" * 300) / "x.json"), "cannot be written")
    one_line_error(otpviz("synth-motions", "-o", tmp_path / ("d" * 300)), "cannot be made")
    if sys.platform.startswith("linux"):  # file systems that refuse new files whatever the permission bits say
        one_line_error(otpviz("eval", motions, "--json", "/proc/x.json"), "/proc/x.json", "cannot write in folder /proc")
        one_line_error(otpviz("export", BUNDLED, "-o", "/sys/x.rrd"), "cannot write in folder /sys")
        one_line_error(otpviz("synth-motions", "-o", "/sys/otpviz-m"), "cannot write in folder /sys")
        one_line_error(otpviz("synth", "--suite", "paper", "--count", "1", "-o", "/proc/otpviz-s"), "cannot write")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["loop", "loop2", "m"]


@pytest.mark.slow
def test_messages_say_what_is_allowed(otpviz, one_line_error, motions, tmp_path):
    one_line_error(otpviz("export", BUNDLED), "Missing option '--out'", "(see otpviz export -h)")
    one_line_error(otpviz("synth", "--scenario", "wave", "-o", tmp_path / "s.db3", "--seed", "abc"), "'--seed'")
    one_line_error(otpviz("eval", motions, "--bogus"), "--bogus")
    one_line_error(otpviz("eval", motions, "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"),
                   "--workers", "--scheduler", "not both")
    one_line_error(otpviz("synth", "--motion", motions / "static_0.csv", "-o", tmp_path / "s.db3"), "_skeleton.npz")
    one_line_error(otpviz("eval", motions, "--json", "-", "--csv", "-"), "only one output")
    for command in ("eval", "sweep", "fit"):
        text = otpviz(command, "-h").stdout
        assert "<list[" not in text and "......" not in text, text
        assert "[PATH]..." in text or "DATA..." in text, text


@pytest.mark.slow
def test_an_interrupted_export_never_replaces_an_existing_output(tmp_path):
    """--force agrees to replace a file with a finished result, not with half of one."""
    from rrd_read import chunks_by_path

    from otpviz.prediction.configs import resolve_configs
    from otpviz.sources.recorded import look_at
    from otpviz.viz.app import export
    from otpviz.viz.rrd_file import interrupted_path

    out = tmp_path / "keep.rrd"
    configs = resolve_configs(["paper"])
    bundled = look_at(BUNDLED)
    assert export(bundled, out, configs).logged.frames == 88
    before = out.read_bytes()

    def progress():
        def on_frame(n):
            if n == 20:
                raise KeyboardInterrupt  # Ctrl-C after the 20th frame
        return on_frame

    done = export(bundled, out, configs, progress=progress)
    assert done.saved.interrupted and done.saved.path == interrupted_path(out) == tmp_path / "keep.interrupted.rrd"
    assert out.read_bytes() == before
    assert done.logged.frames == 20 and done.logged.last[0] == 19
    depth = chunks_by_path(done.saved.path)["/world/camera/depth"]
    assert sum(c.num_rows for c in depth if not c.is_static) == 20
    fresh = tmp_path / "fresh.rrd"
    done = export(bundled, fresh, configs, progress=progress)  # no file before: the partial takes the name
    assert done.saved.path == fresh and not interrupted_path(fresh).exists()


@pytest.mark.slow
def test_ctrl_c_in_a_terminal_stops_a_cluster_batch_in_one_line(dev_set):
    """A terminal's Ctrl-C goes to the whole process group, workers included."""
    proc = subprocess.Popen([sys.executable, "-m", "otpviz", "eval", str(dev_set), "-c", "all", "--workers", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, start_new_session=True)
    try:
        wait_until(lambda: len(_children(proc.pid)) >= 2, 120, "two worker processes")
        time.sleep(3.0)  # started, and importing otpviz
        if proc.poll() is not None:
            pytest.skip("the batch ended before it could be interrupted")
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "Traceback" not in err and len(err.strip().splitlines()) <= 2, err


def _children(pid: int) -> list[int]:
    """Every process whose parent is ``pid`` (from /proc: a fresh Debian has no pgrep)."""
    from pathlib import Path

    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out
