"""The product: export the bundled recording to .rrd, read it back, render it in the real
(headless) viewer, and the command line's errors."""

import json
import os
import re
import signal
import subprocess
import sys

import numpy as np
import pytest
from conftest import BUNDLED, ENV, _free_port, _otpviz as otpviz, wait_until
from rrd_read import chunks_by_path, column

pytestmark = pytest.mark.slow
GREEN, RED = np.array([40, 200, 70]), np.array([230, 50, 40])
PAPER = "fix\\+lin\\+tf"  # the paper's configuration under its own name, escaped in entity paths


def rerun_exe():
    from otpviz.viz.app import rerun_executable

    return rerun_executable()


def n_frames() -> int:
    import json

    return json.loads(BUNDLED.with_suffix(".json").read_text())["n_frames"]


@pytest.fixture(scope="module")
def export_rrd(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "bundled.rrd"
    proc = otpviz("export", BUNDLED, "-o", out, "-c", "fix+lin+tf", "-c", "fix")
    assert proc.returncode == 0, proc.stderr
    assert re.search(rf"wrote .*: {n_frames()} frames, 0..{n_frames() - 1} at 0.00..2.90 s on the sensor clock", proc.stdout), proc.stdout
    from otpviz.bench import EXPORT_LINE  # otpviz bench reads the export's speed from this line

    assert EXPORT_LINE.search(proc.stdout).group(1) == str(n_frames()), proc.stdout
    return out


def rows(chunks):
    return sum(c.num_rows for c in chunks if not c.is_static)


def view_names(path) -> list[str]:
    """The names of the views in an .rrd's blueprint."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    names = []
    for c in reader.stream(store=reader.blueprints()[0]):
        b = c.to_record_batch()
        if "ViewBlueprint:display_name" in b.schema.names:
            names += [v[0] for v in b.column("ViewBlueprint:display_name").to_pylist() if v]
    return names


def latest_at(frames, values, n):
    """What the viewer shows at each frame 0..n-1 of an entity logged on change: the latest value
    at or before it (None before the first)."""
    out, k = [], -1
    for f in range(n):
        while k + 1 < len(frames) and frames[k + 1] <= f:
            k += 1
        out.append(values[k] if k >= 0 else None)
    return out


def test_rrd_holds_every_entity_and_a_row_per_frame(export_rrd):
    n = n_frames()
    chunks = chunks_by_path(export_rrd)
    expected = [
        "/world/camera", "/world/camera/depth", "/world/color_camera", "/world/color_camera/color", "/world/hand/region", "/world/hand/boundary",
        "/world/hand/seed", "/world/hand/approx", "/world/hand/position", "/world/hand/trail", "/world/otp/reference",
        "/events", "/plots/speed", "/plots/delay_ms", "/session/info",
    ]
    for cfg in (PAPER, "fix"):
        expected += [f"/world/otp/{cfg}/{k}" for k in ("static", "dynamic", "integrated", "box/coarse", "box/fine")]
        expected += [f"/plots/error/{cfg}", f"/plots/weight/{cfg}"]
    missing = [p for p in expected if p not in chunks]
    assert not missing, missing
    for p in ("/world/camera/depth", "/world/color_camera/color", "/plots/delay_ms", f"/world/otp/{PAPER}/integrated"):
        assert rows(chunks[p]) == n, p
    # the boxes' colors are logged when they change, and again where the reach timeline starts
    assert 2 <= rows(chunks[f"/world/otp/{PAPER}/box/fine"]) < n / 4
    for path in (f"/world/otp/{PAPER}/integrated", f"/world/otp/{PAPER}/box/fine"):
        timelines = set().union(*(c.timeline_names for c in chunks[path]))
        assert {"frame", "sensor_time", "reach"} <= timelines, path
    _, errs = column(chunks[f"/plots/error/{PAPER}"], "Scalars:scalars")
    assert all(len(e) == 3 for e in errs)  # |error| x, y, z: one series each
    # the box limits: one column from the first frame to the last, at the box sizes
    frames, lims = column(chunks[f"/plots/error/{PAPER}/limit_coarse_y"], "Scalars:scalars")
    assert list(frames) == [0, n - 1] and [v[0] for v in lims] == pytest.approx([0.35, 0.35])


def test_depth_is_logged_losslessly_as_png_at_each_frames_own_time(export_rrd):
    """The .rrd's depth is 16-bit PNG, decoded back it is the recording's depth pixel for pixel,
    with the recording's depth unit; it sits at the frame and sensor time it came with, although
    it is encoded on another thread."""
    import cv2

    from otpviz.sources.realsense import RecordingSource

    chunks = chunks_by_path(export_rrd)["/world/camera/depth"]
    (style,) = [c for c in chunks if c.is_static]
    style = style.to_record_batch()
    assert style.column("EncodedDepthImage:media_type").to_pylist()[0] == ["image/png"]
    frames, blobs = column(chunks, "EncodedDepthImage:blob")
    with RecordingSource(BUNDLED) as src:
        recorded = [(f.depth, f.depth_scale) for f in src]
    assert list(frames) == list(range(len(recorded)))
    assert style.column("EncodedDepthImage:meter").to_pylist()[0][0] == pytest.approx(1.0 / recorded[0][1], rel=1e-6)
    for k in (0, len(recorded) // 2, len(recorded) - 1):
        depth = cv2.imdecode(np.frombuffer(bytes(blobs[k][0]), np.uint8), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16 and np.array_equal(depth, recorded[k][0])

    def sensor_times(path):
        out = {}
        for c in chunks_by_path(export_rrd)[path]:
            if not c.is_static:
                b = c.to_record_batch()
                out |= dict(zip(b.column("frame").to_pylist(), b.column("sensor_time").cast("int64").to_pylist()))
        return out

    assert sensor_times("/world/camera/depth") == sensor_times(f"/world/otp/{PAPER}/integrated")


def test_rrd_explains_itself_and_carries_the_blueprint(export_rrd):
    from rerun.chunk import RrdReader

    reader = RrdReader(str(export_rrd))
    assert len(reader.blueprints()) == 1 and len(reader.recordings()) == 1
    (info,) = chunks_by_path(export_rrd)["/session/info"]
    text = str(info.to_record_batch().to_pylist())
    for needle in ("standing_handover.db3", "otpviz", "pyrealsense2", "rerun-sdk", "\"name\": \"fix+lin+tf\"", "initial_fixation"):
        assert needle in text, needle
    verify = subprocess.run([rerun_exe(), "rrd", "verify", str(export_rrd)], capture_output=True,
                            text=True, timeout=120, env=ENV)
    assert verify.returncode == 0, verify.stderr


def test_boxes_are_red_before_convergence_and_green_after(export_rrd):
    from otpviz.evaluation.metrics import FINE_BOXES_M
    from otpviz.sources.annotations import read_annotation

    ann = read_annotation(BUNDLED)
    chunks = chunks_by_path(export_rrd)
    frames, colors = column(chunks[f"/world/otp/{PAPER}/box/fine"], "Boxes3D:colors")
    colors = latest_at(frames, colors, n_frames())
    frames = list(range(n_frames()))
    _, errs = column(chunks[f"/plots/error/{PAPER}"], "Scalars:scalars")
    errs_x = [e[:1] for e in errs]
    rgba = np.array([c[0] for c in colors], dtype=np.uint32)
    rgb = np.stack([(rgba >> 24) & 255, (rgba >> 16) & 255, (rgba >> 8) & 255], axis=1)
    green = np.all(rgb == GREEN, axis=1)
    red = np.all(rgb == RED, axis=1)
    assert green[-1] and red.any(), "the standing handover converges for the paper's method"
    first_green_for_good = int(np.nonzero(~green)[0][-1]) + 1
    assert red[first_green_for_good - 1]
    assert np.all(green[first_green_for_good:])
    # consistent with the errors logged in the plots: inside the 10 cm box from there on
    assert ann.reference_otp is not None
    assert all(e[0] <= FINE_BOXES_M[0] / 2 + 1e-9 for e in errs_x[-(len(frames) - first_green_for_good):])


@pytest.fixture(scope="module")
def headless_viewer():
    try:
        exe = rerun_exe()
    except FileNotFoundError as exc:
        pytest.skip(str(exc))
    port = _free_port()
    proc = subprocess.Popen([exe, "--headless", "--bind", "127.0.0.1", "--port", str(port), "--window-size", "1600x900"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=ENV, start_new_session=True)
    import socket
    import time

    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.skip(f"the headless viewer cannot start here: {proc.stdout.read().decode(errors='replace')[-300:]}")
        with socket.socket() as sock:
            if sock.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.2)
    else:
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.skip("the headless viewer did not open its port within 60 s")
    import rerun.experimental as rx

    yield rx.ViewerClient(f"rerun+http://127.0.0.1:{port}/proxy")
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10)


def _screenshot(viewer, frame, path, ready):
    """Screenshots of ``frame`` until ``ready(image)`` holds: the viewer loads and draws
    asynchronously, so poll instead of guessing how long it takes."""
    import cv2

    viewer.set_time("frame", sequence=frame, play_state="paused")

    def shot():
        viewer.save_screenshot(str(path))
        img = cv2.imread(str(path))
        img = None if img is None else img[..., ::-1].astype(int)
        return img if img is not None and ready(img) else None

    return wait_until(shot, 60, f"the viewer to draw frame {frame}", every_s=0.5)


def _count(img, color):
    return int((np.abs(img - color).sum(axis=-1) < 40).sum())


def test_viewer_renders_boxes_turning_green(headless_viewer, export_rrd, tmp_path):
    headless_viewer.open(str(export_rrd))

    def red(img):  # reaching: outside the fine box
        return _count(img, RED) > 100 and _count(img, RED) > 3 * _count(img, GREEN)

    def green(img):  # after the transfer: inside
        return _count(img, GREEN) > 100 and _count(img, GREEN) > 3 * _count(img, RED)

    early = _screenshot(headless_viewer, 55, tmp_path / "early.png", red)
    late = _screenshot(headless_viewer, 85, tmp_path / "late.png", green)
    for img in (early, late):
        assert img.shape[0] >= 800 and img.std() > 20, "a blank screenshot"
    assert not green(early) and not red(late)


def test_interrupted_replay_leaves_a_valid_rrd(tmp_path):
    from otpviz.viz.rrd_file import partial_path

    out = tmp_path / "cut.rrd"
    proc = subprocess.Popen([sys.executable, "-m", "otpviz", "replay", str(BUNDLED), "--realtime", "--save", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    # frames arrive at real time (3 s): interrupt once the first ones are in the file
    partial = partial_path(out)  # written under this name until the run ends
    wait_until(lambda: partial.exists() and partial.stat().st_size > 2_000_000, 120, "the replay to write 2 MB")
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert "Traceback" not in stderr and proc.returncode == 130 and not partial.exists()
    n = rows(chunks_by_path(out)["/world/camera/depth"])
    assert 0 < n < n_frames()
    verify = subprocess.run([rerun_exe(), "rrd", "verify", str(out)], capture_output=True, text=True,
                            timeout=120, env=ENV)
    assert verify.returncode == 0, verify.stderr


def test_cli_errors_are_one_line(tmp_path, export_rrd, one_line_error):
    one_line = one_line_error

    one_line(otpviz("export", tmp_path / "missing.db3", "-o", tmp_path / "a.rrd"), "missing.db3", "no such")
    one_line(otpviz("export", BUNDLED, "-o", export_rrd), "exists", "--force")
    one_line(otpviz("export", BUNDLED, "-o", tmp_path / "nodir" / "a.rrd"), "does not exist")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    if os.access(locked, os.W_OK):  # root ignores permissions
        locked.chmod(0o700)
        blocker = tmp_path / "file"
        blocker.write_text("x")
        one_line(otpviz("export", BUNDLED, "-o", blocker / "a.rrd"), "does not exist")
    else:
        one_line(otpviz("export", BUNDLED, "-o", locked / "a.rrd"), "not writable")
    one_line(otpviz("export", BUNDLED, "-o", tmp_path / "b.rrd", "-c", "nope"), "unknown config")
    one_line(otpviz("replay", BUNDLED, "--save", tmp_path / "x.txt"), ".rrd")
    env_no_display = {k: v for k, v in ENV.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-m", "otpviz", "replay", str(BUNDLED)], capture_output=True, text=True,
                          env=env_no_display, timeout=120)
    one_line(proc, "--web", "--save")


def test_end_to_end_eval_on_a_recording_reports_tracking(tmp_path):
    import json

    out = tmp_path / "e.json"
    proc = otpviz("eval", BUNDLED, "-c", "paper", "--json", out)
    assert proc.returncode == 0, proc.stderr
    assert "tracking:" in proc.stdout
    data = json.loads(out.read_text())
    tr = data["tracking"]
    assert set(tr) == {"frames", "lost_frames", "error_median_m", "error_p95_m", "delay_ms_median", "recordings",
                       "visible_frames", "lost_visible_frames", "reach_frames", "reach_lost_frames",
                       "hidden_frames", "hidden_tracked_frames", "hidden_tracked_near_frames", "reach_wrong_frames",
                       "reported_hidden_frames", "visible_reported_hidden_frames", "visible_missed_reasons", "hidden_tracked_starts",
                       "reach_error_median_m", "reach_error_p95_m", "body_error_median_m", "body_error_p95_m"}
    assert tr["frames"] == n_frames() and tr["error_median_m"] < 0.02
    assert tr["recordings"][BUNDLED.stem]["error_median_m"] == tr["error_median_m"]
    assert data["configs"]["paper"]["end_10cm"] == 1.0


def test_phases_are_state_timelines(export_rrd):
    """Each configuration's phase, the tracker's and the body's state: lanes that change when
    the state does, in the order a reach goes through them."""
    chunks = chunks_by_path(export_rrd)

    def lane(path):
        frames, states = column(chunks[path], "StateChange:state")
        return [s[0] for s in states], list(frames)

    for cfg in (PAPER, "fix"):
        states, frames = lane(f"/states/predictor/{cfg}")
        assert states[0] == "waiting" and states[-1] == "ended" and "intent detected" in states
        assert frames == sorted(frames) and len(set(states)) == len(states)  # logged on change only
    states, _ = lane("/states/tracker")
    assert states[:2] == ["initialized", "tracked"]
    assert lane("/states/body")[0][0] == "tracked"


@pytest.fixture(scope="module")
def away_export(variation_set, tmp_path_factory):
    """motion_variation_4 rendered (its sidecar has the true hand and its visibility at every
    frame) and exported with learned: (the recording, the .rrd)."""
    folder = tmp_path_factory.mktemp("away")
    rec, out = folder / "away.db3", folder / "away.rrd"
    assert otpviz("synth", "--motion", variation_set / "motion_variation_4_skeleton.npz", "-o", rec).returncode == 0
    proc = otpviz("export", rec, "-o", out, "-c", "learned")
    assert proc.returncode == 0, proc.stderr
    return rec, out


def test_a_person_who_walks_away_and_back_has_the_prediction_withdrawn_in_the_rrd(away_export):
    """motion_variation_4: the person starts 1.6 m from the robot, walks back out to 3 m and comes
    again. learned's lane goes intent detected -> waiting -> intent detected -> ended; the event
    log says "withdrawn" once, at the frame the lane turns to waiting; no integrated OTP is drawn
    from there until the new intent, and one is on every other frame from the first intent to the
    end."""
    chunks = chunks_by_path(away_export[1])
    frames, states = column(chunks["/states/predictor/learned"], "StateChange:state")
    lane = [(int(f), s[0]) for f, s in zip(frames, states)]
    assert [s for _, s in lane] == ["intent detected", "waiting", "intent detected", "ended"], lane
    away, back = lane[1][0], lane[2][0]
    withdrawn = [e[0] for e in column(chunks["/events"], "TextLog:text")[1] if "[learned]: prediction withdrawn" in e[0]]
    assert len(withdrawn) == 1 and withdrawn[0].startswith(f"frame {away} [learned]")
    f, points = column(chunks["/world/otp/learned/integrated"], "Points3D:positions")
    drawn = {int(k) for k, p in zip(f, points) if p}
    assert not drawn & set(range(away, back)) and set(range(lane[0][0], away)) | set(range(back, int(max(f)) + 1)) <= drawn


def test_the_truth_lane_marks_the_frames_eval_counts_as_wrong(away_export, tmp_path):
    """A render's sidecar knows where the hand is and whether it can be seen: the .rrd's truth lane
    judges every frame against it, and the frames it marks are the ones eval counts. On
    motion_variation_4 the tracker reports the hand for a few frames while it is hidden (eval's
    hidden_tracked_frames), near it on one (the part still in view) and on something else on the
    others, and the lane says "hand hidden, tracked near it" or "... elsewhere" on exactly as many;
    it is one of those or "hand hidden" on exactly eval's hidden frames, and "hand in view, not
    tracked" on its in-view frames lost or reported hidden."""
    from otpviz.evaluation.truth import HIDDEN, HIDDEN_NEAR, HIDDEN_TRACKED, MISSED, ON_HAND, VERDICTS

    rec, rrd = away_export
    out, md, dash = tmp_path / "e.json", tmp_path / "e.md", tmp_path / "e.rrd"
    proc = otpviz("eval", rec, "-c", "learned", "--json", out, "--markdown", md, "--rrd", dash)
    assert proc.returncode == 0, proc.stderr
    tr = json.loads(out.read_text())["tracking"]
    chunks = chunks_by_path(rrd)
    f, states = column(chunks["/states/truth"], "StateChange:state")
    shown = latest_at([int(k) for k in f], [s[0] for s in states], tr["frames"])
    assert set(shown) <= set(VERDICTS) and ON_HAND in shown
    assert shown.count(HIDDEN_TRACKED) + shown.count(HIDDEN_NEAR) == tr["hidden_tracked_frames"]
    assert shown.count(HIDDEN_NEAR) == tr["hidden_tracked_near_frames"] > 0 and shown.count(HIDDEN_TRACKED) > 0
    assert shown.count(HIDDEN) + shown.count(HIDDEN_TRACKED) + shown.count(HIDDEN_NEAR) == tr["hidden_frames"]
    assert shown.count(MISSED) == tr["lost_visible_frames"] + tr["visible_reported_hidden_frames"] > 0
    # eval says why for each of those frames, and how each hidden-but-tracked run began
    assert sum(tr["visible_missed_reasons"].values()) == shown.count(MISSED)
    assert sum(tr["hidden_tracked_starts"].values()) == tr["hidden_tracked_frames"]
    (doc,) = chunks_by_path(dash)["/tracking"]
    table = str(doc.to_record_batch().to_pylist())
    assert all(f"| {why} | {n} |" in table for why, n in (tr["visible_missed_reasons"] | tr["hidden_tracked_starts"]).items())
    why, n = next(iter(tr["visible_missed_reasons"].items()))
    assert f"\u201c{why}\u201d ({n} frames)" in md.read_text()
    config = next(c for c in chunks["/states/truth"] if c.is_static).to_record_batch()
    assert config.column("StateConfiguration:values").to_pylist()[0] == list(VERDICTS)


def test_a_hidden_track_is_drawn_apart_in_the_rrd(tmp_path):
    """A hand leaving the view at the image's right edge, tracked into an .rrd and read back: the
    frames the tracker says hidden have their position at world/hand/hidden (grey) and none at
    world/hand/position, the others the reverse, and the tracker's lane says "hidden"."""
    import rerun as rr

    from otpviz.geometry import CameraMount, Intrinsics, project
    from otpviz.prediction.otp import PredictorConfig
    from otpviz.session import Session, run
    from otpviz.sources.analytic import depth_frame, person_scene
    from otpviz.tracking.init import PixelInitializer
    from otpviz.tracking.tracker import HandTracker
    from otpviz.types import TrackStatus
    from otpviz.viz.app import blueprint_for, session_info
    from otpviz.viz.rerun_sink import RerunSink
    from otpviz.viz.rrd_file import saved_rrd

    intr, cfg = Intrinsics.d435_depth(424, 240), PredictorConfig()
    hands = [np.array([0.55 + 0.04 * k, 0.05, 1.0]) for k in range(12)]
    frames = [depth_frame(person_scene(h, hand_radius_m=0.04).render(intr), intr, k / 30, k) for k, h in enumerate(hands)]
    u, v = (int(round(c)) for c in project(intr, hands[0]))
    session = Session(HandTracker(initializer=PixelInitializer(u, v), mount=CameraMount()), [cfg], None)
    statuses = {}

    class Statuses:
        def on_frame(self, sf):
            statuses[sf.observation.frame_number] = sf.observation.status

        def close(self):
            pass

    out = tmp_path / "hidden.rrd"
    rec = rr.RecordingStream("otpviz", recording_id="hidden-track")
    with saved_rrd(rec, out, blueprint_for([cfg])):
        run(frames, session, [RerunSink(rec, [cfg.name], session.tracker.mount, session_info("analytic", [cfg], None)), Statuses()])
    chunks = chunks_by_path(out)
    hidden = {k for k, s in statuses.items() if s is TrackStatus.HIDDEN}
    assert hidden and len(hidden) < len(statuses)
    drawn = {path: {f for f, p in zip(*column(chunks[path], "Points3D:positions")) if p}
             for path in ("/world/hand/hidden", "/world/hand/position")}
    assert drawn["/world/hand/hidden"] == hidden
    assert drawn["/world/hand/position"] == {k for k, s in statuses.items() if s is not TrackStatus.HIDDEN}
    _, lanes = column(chunks["/states/tracker"], "StateChange:state")
    assert ["hidden"] in lanes
    # the event log says why, once as the hidden stretch starts
    _, texts = column(chunks["/events"], "TextLog:text")
    said = [t[0] for t in texts if t and ": hidden (" in t[0]]
    assert said == [f"frame {min(hidden)}: hidden (the hand runs into the image's edge: part of it, or all, is out of view)"]


def test_the_region_behind_a_nearer_surface_is_drawn_in_the_rrd(tmp_path):
    """A forearm whose end a sphere 25 cm nearer the camera covers, tracked into an .rrd and read
    back: world/hand/behind holds the region's points next to the cover (the tracker's own, in
    the robot frame), and nothing on the frames where the same arm is in the open."""
    import rerun as rr

    from otpviz.geometry import CameraMount, Intrinsics, project
    from otpviz.prediction.otp import PredictorConfig
    from otpviz.session import Session, run
    from otpviz.sources.analytic import depth_frame
    from otpviz.tracking.init import PixelInitializer
    from otpviz.tracking.tracker import HandTracker
    from otpviz.viz.app import blueprint_for, session_info
    from otpviz.viz.rerun_sink import RerunSink
    from otpviz.viz.rrd_file import saved_rrd
    from scenes import forearm

    intr, cfg, mount = Intrinsics.d435_depth(640, 480), PredictorConfig(), CameraMount()
    end = np.array([0.05, 0.10, 1.3])
    frames = [depth_frame(forearm(end, covered=k >= 2)[3].render(intr), intr, k / 30, k) for k in range(4)]
    _, elbow, _, _ = forearm(end)
    u, v = (int(round(c)) for c in project(intr, end + 0.12 * (elbow - end) / np.linalg.norm(elbow - end)))
    session = Session(HandTracker(initializer=PixelInitializer(u, v), mount=mount), [cfg], None)
    behind = {}

    class Behind:
        def on_frame(self, sf):
            obs = sf.observation
            behind[obs.frame_number] = None if obs.behind is None else mount.to_robot(obs.behind)

        def close(self):
            pass

    out = tmp_path / "behind.rrd"
    rec = rr.RecordingStream("otpviz", recording_id="behind")
    with saved_rrd(rec, out, blueprint_for([cfg])):
        run(frames, session, [RerunSink(rec, [cfg.name], mount, session_info("analytic", [cfg], None)), Behind()])
    logged = dict(zip(*column(chunks_by_path(out)["/world/hand/behind"], "Points3D:positions")))
    assert set(logged) == {0, 1, 2, 3}
    assert not logged[0] and not logged[1] and len(behind[0]) == 0
    for k in (2, 3):
        assert len(logged[k]) == len(behind[k]) > 0
        np.testing.assert_allclose(np.array(logged[k], float), behind[k], atol=1e-5)


def test_a_hidden_track_and_an_abandoned_reach_show_as_such():
    """The tracker's lane says hidden, not tracked, for a HIDDEN observation; a predictor's lane
    goes back to "intent detected" when a reach is abandoned, and the event says why."""
    from types import SimpleNamespace

    from otpviz.types import Event, HandObservation, Phase, PredictionStep, TrackStatus
    from otpviz.viz.rerun_sink import describe_event, predictor_state, tracker_state

    hidden = HandObservation(1.0, 30, TrackStatus.HIDDEN, position=np.array([0.8, 0.0, 1.0]))
    assert tracker_state(hidden) == "hidden" and not hidden.seen
    assert tracker_state(SimpleNamespace(status=TrackStatus.TRACKING, events=())) == "tracked"
    abandoned = PredictionStep(t=2.0, phase=Phase.FIXATION, events=(Event.ABANDONED,))
    assert predictor_state(abandoned, "after the peak") == "intent detected"
    assert "far from the robot" in describe_event(Event.ABANDONED, abandoned)
    withdrawn = PredictionStep(t=3.0, phase=Phase.IDLE, events=(Event.WITHDRAWN,))
    assert predictor_state(withdrawn, "intent detected") == "waiting"
    assert "went back out of the start distance" in describe_event(Event.WITHDRAWN, withdrawn)


def test_export_of_a_time_window_with_thinned_heavy_streams(tmp_path, otpviz):
    """--from/--to keep the frames of a window, --every N thins depth, color and point clouds,
    never the predictions: a small file for a bug report."""
    out = tmp_path / "cut.rrd"
    proc = otpviz("export", BUNDLED, "-o", out, "--from", "1.0", "--to", "2.5", "--every", "4")
    assert proc.returncode == 0, proc.stderr
    chunks = chunks_by_path(out)
    times = json.loads(BUNDLED.with_suffix(".json").read_text())["hand_truth"]
    in_window = [t for t, *_ in times if 1.0 <= t <= 2.5]
    assert rows(chunks["/world/otp/paper/integrated"]) == len(in_window)
    assert rows(chunks["/world/otp/paper/box/fine"]) >= 1  # logged on change, and on the window's first frame
    assert rows(chunks["/world/camera/depth"]) == -(-len(in_window) // 4)
    for c in chunks["/world/otp/paper/integrated"]:
        if not c.is_static:
            t = c.to_record_batch().column("sensor_time").cast("int64").to_numpy() / 1e9
            assert np.all((t >= 1.0 - 1e-6) & (t <= 2.5 + 1e-6))
    assert out.stat().st_size < 0.4 * BUNDLED.stat().st_size


def test_eval_dashboard(tmp_path, otpviz):
    """eval --rrd: the paper's figures over the movement with every configuration side by side,
    the share inside the boxes against lead time, and a table with a row per motion."""
    from conftest import write_motions

    motions = write_motions(tmp_path / "m", 4, seed=3)
    out = tmp_path / "dash.rrd"
    proc = otpviz("eval", motions, "-c", "paper", "-c", "extended", "--rrd", out)
    assert proc.returncode == 0, proc.stderr
    chunks = chunks_by_path(out)
    (inside,) = [c.to_record_batch() for c in chunks["/movement/inside/paper/15cm"] if not c.is_static]
    assert inside.column("movement").to_pylist() == list(range(0, 101, 5))
    share = [v[0] for v in inside.column("Scalars:scalars").to_pylist()]
    assert all(0.0 <= v <= 1.0 for v in share)
    (bars,) = [c.to_record_batch().to_pylist()[0] for c in chunks["/lead/15cm/paper"]]
    assert bars["BarChart:abscissa"][0]["buffer"] == [100.0 * k for k in range(11)]  # ms before the transfer
    # the end of the movement is the transfer: the same share as 0 ms before it
    assert share[-1] == pytest.approx(bars["BarChart:values"][0]["buffer"][0])
    assert "/movement/error/extended/y_median" in chunks
    assert sum(c.num_rows for c in chunks["/motions/paper"] if not c.is_static) == 4
    # every motion browsable on the motion timeline: its hand, the reference and where each
    # configuration's prediction ended, which lies the motion's end error from the reference
    data = json.loads(proc_json(otpviz, motions, tmp_path).read_text())
    ends = {(m["name"], m["config"]): m["end_error"] for m in data["motions"]}

    def by_motion(path, name):
        out = {}
        for c in chunks[path]:
            if not c.is_static:
                b = c.to_record_batch()
                out.update(zip(b.column("motion").to_pylist(), b.column(name).to_pylist()))
        return out

    assert sorted(by_motion("/motion/hand", "LineStrips3D:strips")) == [0, 1, 2, 3]
    refs = by_motion("/motion/reference", "Points3D:positions")
    names = by_motion("/motions/paper", "name")
    for cfg, part in (("paper", "paper"), ("extended", "extended")):
        for k, end in by_motion(f"/motion/otp/{part}/end", "Points3D:positions").items():
            error = np.abs(np.subtract(end[0], refs[k][0]))
            np.testing.assert_allclose(error, ends[(_first(names[k]), cfg)], atol=1e-4)
    assert "end error" in str([c.to_record_batch().column("TextDocument:text").to_pylist() for c in chunks["/motion/figures"]])
    # the table says when each prediction ended against the transfer, as the JSON does
    lags = {m["name"]: m["end_lag_s"] for m in data["motions"] if m["config"] == "extended"}
    for k, lag in by_motion("/motions/extended", "end_lag_s").items():
        expected = lags[_first(names[k])]
        assert (np.isnan(lag[0]) and expected is None) or lag[0] == pytest.approx(expected, abs=1e-4)
    proc = otpviz("eval", motions, "--rrd", tmp_path / "d.txt")
    assert proc.returncode == 2 and "--rrd" in proc.stderr
    # on recordings, the tracking figures come along
    md, js = tmp_path / "r.md", tmp_path / "r.json"
    proc = otpviz("eval", BUNDLED, "--rrd", tmp_path / "r.rrd", "--markdown", md, "--json", js)
    assert proc.returncode == 0, proc.stderr
    tr = json.loads(js.read_text())["tracking"]
    assert (f"Hand in view: {tr['visible_frames']} frames, {tr['lost_visible_frames']} lost" in md.read_text()
            and f"{tr['reach_wrong_frames']} of {tr['reach_frames']} frames tracked more than 15 cm off" in md.read_text())
    chunks = chunks_by_path(tmp_path / "r.rrd")
    (doc,) = chunks["/tracking"]
    assert "error_median_m" in str(doc.to_record_batch().to_pylist()) and BUNDLED.stem in str(doc.to_record_batch().to_pylist())
    # and where the chain loses: its sidecar has the true hand and chest at every frame
    (doc,) = chunks["/replays"]
    text = str(doc.to_record_batch().to_pylist())
    assert all(f"| paper | {inputs} |" in text for inputs in ("end to end", "true hand", "true chest", "true hand and chest",
                                                                  "truth where visible", "no tracker"))
    assert "paper, true hand" in str([c.to_record_batch().column("TextDocument:text").to_pylist() for c in chunks["/motion/figures"]])


def _saturated(img) -> int:
    """Pixels of a plotted colour: the viewer's background and text are grey."""
    return int(((img.max(axis=-1) - img.min(axis=-1)) > 80).sum())


def test_viewer_renders_the_dashboard_and_a_session_after_it(headless_viewer, tmp_path, otpviz):
    """eval --rrd in the real viewer: error curves over the movement (top left) and bars against
    lead time (top right) are drawn. A session's recording opened after it gets its own layout
    back, state timeline included (the viewer keeps one blueprint per application)."""
    from conftest import write_motions

    out = tmp_path / "dash.rrd"
    proc = otpviz("eval", write_motions(tmp_path / "m", 4, seed=3), "-c", "paper", "-c", "extended", "--rrd", out)
    assert proc.returncode == 0, proc.stderr
    headless_viewer.open(str(out))

    def drawn(img):
        h, w = img.shape[:2]
        top = slice(int(0.07 * h), int(0.55 * h))
        return _saturated(img[top, : w // 3]) > 300 and _saturated(img[top, 2 * w // 3 :]) > 5000

    path = tmp_path / "dash.png"
    wait_until(lambda: (headless_viewer.save_screenshot(str(path)), drawn(_read(path)))[1], 60, "the dashboard to draw",
               every_s=0.5)
    assert not _state_lanes_drawn(_read(path))
    session = tmp_path / "session.rrd"
    proc = otpviz("export", BUNDLED, "-o", session, "--to", "1.0")
    assert proc.returncode == 0, proc.stderr
    headless_viewer.open(str(session))
    _screenshot(headless_viewer, 20, tmp_path / "session.png", _state_lanes_drawn)


def _state_lanes_drawn(img) -> bool:
    """The session layout's state timeline (left, under the 3D view): coloured lanes of the
    predictor's phase, the tracker's and the body's state. The dashboard has grey table text
    there."""
    h, w = img.shape[:2]
    return _saturated(img[int(0.49 * h) : int(0.62 * h), : int(0.55 * w)]) > 20000


def proc_json(otpviz, motions, tmp_path):
    out = tmp_path / "dash.json"
    proc = otpviz("eval", motions, "-c", "paper", "-c", "extended", "--json", out)
    assert proc.returncode == 0, proc.stderr
    return out


def _first(v):
    return v[0] if isinstance(v, list) else v


def _read(path):
    import cv2

    img = cv2.imread(str(path))
    return np.zeros((10, 10, 3), int) if img is None else img[..., ::-1].astype(int)


ORANGE = np.array([250, 120, 0])


def test_unaligned_color_gets_its_own_camera(headless_viewer, tmp_path, otpviz):
    """A D435's native color stream (its own intrinsics, 15 mm beside the depth camera): the
    .rrd places a color camera with that pinhole at the recording's extrinsics, and the viewer's
    color view draws the image."""
    from test_sources import COLOR_INTR, DEPTH_TO_COLOR, SMALL

    from otpviz.geometry import CameraMount
    from otpviz.sources.realsense import RecordingWriter

    rec = tmp_path / "native.db3"
    rng = np.random.default_rng(0)
    with RecordingWriter(rec, SMALL, 30, color_intrinsics=COLOR_INTR, depth_to_color=DEPTH_TO_COLOR) as w:
        for k in range(6):
            depth = rng.integers(500, 3000, (SMALL.height, SMALL.width), dtype=np.uint16)
            w.write(depth, k / 30, k, np.broadcast_to(ORANGE.astype(np.uint8), (COLOR_INTR.height, COLOR_INTR.width, 3)))
    out = tmp_path / "native.rrd"
    proc = otpviz("export", rec, "-o", out)
    assert proc.returncode == 0, proc.stderr
    static = {}
    for c in chunks_by_path(out)["/world/color_camera"]:
        b = c.to_record_batch()
        static.update({n: _first(b.column(n).to_pylist()[0]) for n in b.schema.names if ":" in n})
    assert static["Pinhole:resolution"] == [320.0, 180.0]
    np.testing.assert_allclose(np.reshape(static["Pinhole:image_from_camera"], (3, 3)).T,
                               [[228.0, 0, 161.5], [0, 229.0, 90.2], [0, 0, 1]], rtol=1e-6)
    # robot from color = robot from depth (the default mount) times depth from color
    mount = CameraMount()
    r = mount.rotation @ DEPTH_TO_COLOR[:3, :3].T
    np.testing.assert_allclose(np.reshape(static["Transform3D:mat3x3"], (3, 3)).T, r, atol=1e-6)
    np.testing.assert_allclose(static["Transform3D:translation"], mount.position_m - r @ DEPTH_TO_COLOR[:3, 3], atol=1e-6)
    assert rows(chunks_by_path(out)["/world/color_camera/color"]) == 6

    headless_viewer.open(str(out))

    def color_view_drawn(img):  # top right: the color view beside the depth view
        h, w = img.shape[:2]
        return _count(img[: h // 2, int(0.8 * w):], ORANGE) > 2000

    _screenshot(headless_viewer, 3, tmp_path / "native.png", color_view_drawn)


def test_learned_draws_its_90_percent_region_around_its_otp(tmp_path, otpviz):
    """learned's predicted spread: an ellipsoid centred on the integrated OTP on every frame with
    a prediction, with positive half-axes, and on no other frame."""
    out = tmp_path / "learned.rrd"
    proc = otpviz("export", BUNDLED, "-o", out, "-c", "learned")
    assert proc.returncode == 0, proc.stderr
    chunks = chunks_by_path(out)
    frames, centers = column(chunks["/world/otp/learned/spread"], "Ellipsoids3D:centers")
    _, halves = column(chunks["/world/otp/learned/spread"], "Ellipsoids3D:half_sizes")
    p_frames, points = column(chunks["/world/otp/learned/integrated"], "Points3D:positions")
    integrated = dict(zip(p_frames, points))
    drawn = [k for k, c in enumerate(centers) if c]
    assert drawn and len(drawn) == sum(1 for p in points if p)
    for k in drawn:
        np.testing.assert_allclose(centers[k][0], integrated[frames[k]][0], atol=1e-6)
        assert all(h > 0 for h in halves[k][0])


def test_learned_plots_its_time_to_transfer_beside_the_true_time_left(dev_set, tmp_path, otpviz, export_rrd):
    """A dev walker rendered and exported with learned: its estimate of the time left to the
    transfer is plotted from its first prediction to the end of the reach, which comes on the
    first step near the robot where the estimate has run out; beside it the true time left (the
    sidecar's transfer time less the frame's). The estimate follows the truth. A session
    without learned has neither the plot nor its view."""
    rec, out = tmp_path / "walker.db3", tmp_path / "walker.rrd"
    assert otpviz("synth", "--motion", dev_set / "motion_normal_0_skeleton.npz", "-o", rec).returncode == 0
    proc = otpviz("export", rec, "-o", out, "-c", "learned", "-c", "paper")
    assert proc.returncode == 0, proc.stderr
    chunks = chunks_by_path(out)
    t, estimate = column(chunks["/plots/time_to_transfer/learned"], "Scalars:scalars", index="sensor_time")
    t_ref, left = column(chunks["/plots/time_to_transfer/reference"], "Scalars:scalars", index="sensor_time")
    estimate, left = (np.array([v[0] for v in vs]) for vs in (estimate, left))
    transfer_time = json.loads(rec.with_suffix(".json").read_text())["transfer_time"]
    frames, points = column(chunks["/world/otp/learned/integrated"], "Points3D:positions")
    predicting = [f for f, p in zip(frames, points) if p]
    estimated = list(column(chunks["/plots/time_to_transfer/learned"], "Scalars:scalars")[0])
    assert estimated == list(range(predicting[0], estimated[-1] + 1))  # every frame from the first prediction
    assert len(estimate) > 5 and (estimate[:-1] > 0).all() and estimate[-1] <= 0  # ended as it ran out
    assert t_ref[0] == t[0] and t_ref[-1] > t[-1]  # the truth from the first estimate to the recording's end
    np.testing.assert_allclose(left, transfer_time - t_ref, atol=1e-6)
    assert np.median(np.abs(estimate - (transfer_time - t))) < 0.15
    ended = [e[0] for e in column(chunks["/events"], "TextLog:text")[1] if "[learned]: end of prediction" in e[0]]
    assert ended == [f"frame {estimated[-1]} [learned]: end of prediction: the estimated time to the transfer ran out "
                     f"({estimate[-1]:+.2f} s)"]
    assert "time to the transfer (s)" in view_names(out)
    assert "time to the transfer (s)" not in view_names(export_rrd)
    assert not [p for p in chunks_by_path(export_rrd) if p.startswith("/plots/time_to_transfer")]
