"""``otpviz live`` on frames arriving at a camera's pace: a recording played as a camera
(``--playback``, librealsense's real-time playback), the reader that queues the camera's frames,
the logging that runs behind the session, and what the viewer says was lost or thinned."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import BUNDLED, ENV, wait_until
from rrd_read import chunks_by_path, column

from otpviz.sources.realsense import LiveConfig, LiveSource


def _per_frame(path: Path, entity: str, component: str = "Points3D:positions") -> dict[int, list]:
    frames, values = column(chunks_by_path(path).get(entity, []), component)
    return {int(f): v for f, v in zip(frames, values)}


def _n_frames(recording: Path) -> int:
    return json.loads(recording.with_suffix(".json").read_text())["n_frames"]


@pytest.mark.slow
def test_live_playback_tracks_every_frame_and_predicts_what_export_does(tmp_path, otpviz):
    """The bundled recording played as a camera at 30 fps, two configurations, into an .rrd: every
    recorded frame is tracked, and the hand and every OTP equal export's on every frame."""
    configs = ("-c", "paper", "-c", "learned")
    live, offline = tmp_path / "live.rrd", tmp_path / "export.rrd"
    proc = otpviz("live", "--playback", BUNDLED, *configs, "--save", live)
    assert proc.returncode == 0, proc.stderr
    assert f": {_n_frames(BUNDLED)} frames, " in proc.stdout and "lost" not in proc.stderr
    assert otpviz("export", BUNDLED, *configs, "-o", offline).returncode == 0
    for entity in ("/world/hand/position", "/world/otp/paper/integrated", "/world/otp/learned/integrated",
                   "/world/otp/learned/static", "/world/body/chest"):
        got, expected = _per_frame(live, entity), _per_frame(offline, entity)
        assert sorted(got) == sorted(expected) and len(got) > 0.8 * _n_frames(BUNDLED), entity
        for frame, value in expected.items():
            np.testing.assert_array_equal(got[frame], value, err_msg=f"{entity} at frame {frame}")
    lost = _per_frame(live, "/plots/frames/lost", "Scalars:scalars")
    assert len(lost) == _n_frames(BUNDLED) and max(v[0] for v in lost.values()) == 0


def test_a_written_recording_plays_for_its_frames_span(tmp_path):
    """The writer stamps every message at its frame's time: librealsense's playback lasts as long
    as the frames span, however fast the file was written (a render writes faster than real time)."""
    import pyrealsense2 as rs

    from otpviz.geometry import Intrinsics
    from otpviz.sources.realsense import RecordingWriter

    path, fps, n = tmp_path / "fast.db3", 90, 45
    intr = Intrinsics.d435_depth(424, 240)
    with RecordingWriter(path, intr, fps) as w:
        for k in range(n):
            w.write(np.full((240, 424), 1000 + k, np.uint16), 5.0 + k / fps, k, np.zeros((240, 424, 3), np.uint8))
    duration = rs.context().load_device(str(path)).as_playback().get_duration().total_seconds()
    assert duration == pytest.approx((n - 1) / fps, rel=0.01)
    # the bundled recording was written the same way
    bundled = rs.context().load_device(str(BUNDLED)).as_playback().get_duration().total_seconds()
    assert bundled == pytest.approx((_n_frames(BUNDLED) - 1) / 30, rel=0.01)


@pytest.mark.slow
def test_a_slow_consumer_loses_frames_and_each_frame_says_how_many(tmp_path):
    """The reader queues 5 frames; a consumer that stops for 0.5 s (15 frames at 30 fps) loses
    the ones that did not fit. Frames handed over plus frames lost equal the recording's, and the
    frame after each loss counts it."""
    seen, lost_before = [], []
    with LiveSource(LiveConfig(playback=BUNDLED, queue_frames=5)) as cam:
        for k, frame in enumerate(cam):
            seen.append(frame.frame_number)
            lost_before.append(frame.lost_before)
            if k == 20:
                time.sleep(0.5)
    assert cam.tracked == len(seen) and cam.lost == sum(lost_before) > 0
    assert len(seen) + cam.lost == _n_frames(BUNDLED)
    for k in range(1, len(seen)):  # a frame's count is the gap before it in the frame numbers
        assert seen[k] - seen[k - 1] - 1 == lost_before[k]


@pytest.mark.slow
def test_a_looping_playback_numbers_and_times_its_frames_on(tmp_path):
    """--loop: a short recording as a long session, each pass after the last on both clocks."""
    n = _n_frames(BUNDLED)
    frames = []
    with LiveSource(LiveConfig(playback=BUNDLED, loop=True)) as cam:
        for frame in cam:
            frames.append((frame.frame_number, frame.timestamp_s, frame.lost_before))
            if len(frames) + sum(f[2] for f in frames) >= 2 * n + 20:
                break
        loops = cam.loops
    numbers, times, lost = (np.array(c) for c in zip(*frames))
    assert loops == 2
    # every step one frame on, or as many as were lost before it: no pass restarts the clocks
    np.testing.assert_array_equal(np.diff(numbers), 1 + lost[1:])
    np.testing.assert_allclose(np.diff(times), (1 + lost[1:]) / 30.0, atol=2e-3)
    assert numbers[-1] - numbers[0] + 1 >= 2 * n + 20


@pytest.mark.slow
def test_the_viewer_counts_what_it_thinned_and_what_was_lost(tmp_path):
    """A viewer made slow on purpose (the sink sleeps on every frame): the background sink thins
    heavy streams while it is behind and never the hand or the OTPs. In the .rrd the frames
    without depth are the frames the plot counts as thinned, every frame has its hand and OTP, and
    the lost-frames plot ends at what the camera lost."""
    from otpviz.prediction.configs import resolve_configs
    from otpviz.session import build_session, run
    from otpviz.sources.recorded import look_at
    from otpviz.viz.app import blueprint_for, new_recording
    from otpviz.viz.rerun_sink import BackgroundSink, RerunSink
    from otpviz.viz.rrd_file import saved_rrd

    class SlowSink(RerunSink):
        def on_frame(self, sf, behind=False):
            time.sleep(0.04)  # slower than the camera's 33 ms
            super().on_frame(sf, behind)

    configs = resolve_configs(["paper"])
    out, rec = tmp_path / "slow.rrd", new_recording("slow")
    ann = look_at(BUNDLED).annotation
    with LiveSource(LiveConfig(playback=BUNDLED, queue_frames=10)) as cam, saved_rrd(rec, out, blueprint_for(configs)):
        session = build_session(configs, ann)
        sink = SlowSink(rec, ["paper"], session.tracker.mount, {}, live=True)
        background = BackgroundSink(sink, thin_at=3)
        n = run(cam, session, [background])
    assert n == cam.tracked and sink.thinned > 0 and sink.lost == cam.lost
    depth_frames = set(_per_frame(out, "/world/camera/depth", "EncodedDepthImage:blob"))
    hands = _per_frame(out, "/world/hand/position")
    otps = _per_frame(out, "/world/otp/paper/integrated")
    thinned = _per_frame(out, "/plots/frames/thinned", "Scalars:scalars")
    lost = _per_frame(out, "/plots/frames/lost", "Scalars:scalars")
    assert len(thinned) == n and len(hands) == n and len(otps) == n
    assert n - len(depth_frames) == sink.thinned == max(v[0] for v in thinned.values())
    assert max(v[0] for v in lost.values()) == cam.lost


@pytest.mark.parametrize("fps, every", [(90, 3), (60, 2), (30, 1)])
def test_live_heavy_streams_are_due_at_30_a_second_on_the_sensor_clock(fps, every):
    """At 90 fps every third frame logs its depth, color and clouds, at 60 every second, at 30
    all; a frame up to 2 ms early on a jittery clock is still the one due."""
    from otpviz.viz.rerun_sink import LIVE_HEAVY_HZ, heavy_due

    rng = np.random.default_rng(0)
    times = 5.0 + np.arange(3 * fps) / fps + rng.uniform(-0.0015, 0.0015, 3 * fps)
    due, next_s = [], None
    for t in times:
        d, next_s = heavy_due(float(t), next_s, 1.0 / LIVE_HEAVY_HZ)
        due.append(d)
    assert np.flatnonzero(due).tolist() == list(range(0, 3 * fps, every))


def test_live_heavy_streams_keep_30_a_second_at_a_rate_that_is_no_multiple_and_after_a_gap():
    """At 45 fps the grid keeps 30 a second on average (two of every three frames); after frames
    lost for more than a period the next frame is due and the grid starts from it."""
    from otpviz.viz.rerun_sink import heavy_due

    period, due, next_s = 1 / 30, [], None
    times = [k / 45 for k in range(90)] + [3.0 + k / 45 for k in range(9)]  # then 1 s lost
    for t in times:
        d, next_s = heavy_due(t, next_s, period)
        due.append(d)
    assert sum(due[:90]) == 60
    assert due[90:] == [True, False, True, True, False, True, True, False, True]  # on a grid from 3.0 s


def test_the_background_sink_logs_while_the_session_waits_and_when_its_queue_is_full():
    """The logging thread takes its turns while the session waits for a frame; a session that
    never waits still gets its frames logged when the queue is full (the session then waits for
    the logging), and close logs everything queued."""
    from otpviz.session import run
    from otpviz.viz.rerun_sink import BackgroundSink

    class Recorder:
        def __init__(self):
            self.frames, self.closed, self.nice = [], False, []
            self.yield_point = lambda: None

        def on_frame(self, sf, behind=False):
            self.frames.append(sf)
            self.nice.append(os.getpriority(os.PRIO_PROCESS, threading.get_native_id()))

        def close(self):
            self.closed = True

    sink = Recorder()
    background = BackgroundSink(sink, capacity=2, turn_wait_s=60.0)
    background.on_frame("a")
    time.sleep(0.3)
    assert sink.frames == []  # the session has not waited yet
    background.session_waiting.set()
    wait_until(lambda: sink.frames == ["a"], 10, "the frame to be logged")
    background.session_waiting.clear()
    for sf in "bcdef":  # a queue of 2: the session waits for the logging, which logs meanwhile
        background.on_frame(sf)
    background.close()
    assert "".join(sink.frames) == "abcdef" and sink.closed
    if sys.platform == "linux":  # the logging thread gives way to the session on the CPU too
        assert min(sink.nice) >= min(19, os.getpriority(os.PRIO_PROCESS, os.getpid()) + 10)

    class Session:  # run() says the session waits while it reads the source, and only then
        def __init__(self):
            self.process = lambda frame: [waiting.is_set()]
            self.flush = lambda: []

    waiting, seen = threading.Event(), []

    def source():
        for k in range(3):
            seen.append(waiting.is_set())
            yield k

    out = Recorder()
    assert run(source(), Session(), [out], waiting=waiting) == 3
    assert seen == [True] * 3 and out.frames == [False] * 3


def test_a_frame_queued_behind_the_logging_lets_its_images_go():
    """While the logging is behind, a queued frame keeps no depth or color (a slow viewer must not
    hold 2 MB a frame), and it is logged as thinned."""
    from otpviz.geometry import Intrinsics
    from otpviz.session import SessionFrame
    from otpviz.types import Frame, HandObservation, TrackStatus
    from otpviz.viz.rerun_sink import BackgroundSink

    class Recorder:
        def __init__(self):
            self.got = []
            self.yield_point = lambda: None

        def on_frame(self, sf, behind=False):
            self.got.append((sf.frame.depth.size, sf.observation.frame.depth.size, sf.frame.color is None, behind))

        def close(self):
            pass

    def session_frame(k):
        frame = Frame(np.ones((480, 848), np.uint16), 0.001, Intrinsics.d435_depth(848, 480), k / 90, k, 0.0,
                      color=np.zeros((480, 848, 3), np.uint8))
        return SessionFrame(k, frame, HandObservation(k / 90, k, TrackStatus.LOST, frame=frame), {})

    sink = Recorder()
    background = BackgroundSink(sink, thin_at=0, turn_wait_s=60.0)  # the logging waits: frames pile up
    for k in range(4):
        background.on_frame(session_frame(k))
    background.close()
    full, light = (480 * 848, 480 * 848, False), (0, 0, True)
    assert sink.got[0][:3] == full and sink.got[-1] == (*light, True)  # the first was queued before any other
    assert all(g[:3] == full or g == (*light, True) for g in sink.got)


@pytest.mark.slow
def test_live_at_90_fps_logs_every_frame_and_depth_at_30_a_second(tmp_path, otpviz):
    """A 90 fps recording played as a camera: every frame delivered is tracked and logged (its
    delay plotted), and depth every 1/30 s on the sensor clock."""
    from otpviz.geometry import Intrinsics
    from otpviz.sources.realsense import RecordingWriter

    rec, out, fps, n = tmp_path / "wall90.db3", tmp_path / "live.rrd", 90, 90
    with RecordingWriter(rec, Intrinsics.d435_depth(424, 240), fps) as w:
        for k in range(n):
            w.write(np.full((240, 424), 2000, np.uint16), k / fps, k, np.zeros((240, 424, 3), np.uint8))
    proc = otpviz("live", "--playback", rec, "--save", out)
    assert proc.returncode == 0, proc.stderr
    delays = _per_frame(out, "/plots/delay_ms", "Scalars:scalars")
    lost = _per_frame(out, "/plots/frames/lost", "Scalars:scalars")
    thinned = int(max(v[0] for v in _per_frame(out, "/plots/frames/thinned", "Scalars:scalars").values()))
    depth = sorted(_per_frame(out, "/world/camera/depth", "EncodedDepthImage:blob"))
    assert len(delays) + max(v[0] for v in lost.values()) == n
    # depth never more often than every 1/30 s, and on every frame due unless the logging fell
    # behind and let that frame's images go (a busy machine: counted as thinned)
    assert np.all(np.diff(depth) >= 3) and len(depth) + thinned >= len(delays) // 3 - 1
    if len(delays) == n and not thinned:  # no frame lost or thinned: exactly the frames due
        assert depth == list(range(0, n, 3))


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_live_playback_leaves_a_valid_rrd_and_no_process(tmp_path, sig):
    """A recording played as a camera, stopped half-way: exit 130, a readable .rrd of the frames
    tracked, and nothing left running."""
    out = tmp_path / "live.rrd"
    proc = subprocess.Popen([sys.executable, "-m", "otpviz", "live", "--playback", str(BUNDLED), "--save", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, start_new_session=True)
    partial = out.with_name(f".{out.name}.partial")
    wait_until(lambda: partial.exists() and partial.stat().st_size > 200_000, 60, "live to log some frames")
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    frames = _per_frame(out, "/world/hand/position")
    assert 0 < len(frames) < _n_frames(BUNDLED)
    assert _in_group(proc.pid) == []


def _in_group(pgid: int) -> list[int]:
    """The processes still in process group ``pgid`` (from /proc: a fresh Debian has no pgrep)."""
    left = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # it ended meanwhile
            continue
        if int(fields[2]) == pgid:  # after the name: state, ppid, pgrp
            left.append(int(stat.parent.name))
    return left


@pytest.mark.slow
def test_live_refuses_bad_playback_input_in_one_line(tmp_path, otpviz, one_line_error):
    bad = tmp_path / "bad.db3"
    bad.write_bytes(b"not sqlite")
    one_line_error(otpviz("live", "--playback", tmp_path / "missing.db3", "--save", tmp_path / "a.rrd"), "missing.db3")
    one_line_error(otpviz("live", "--playback", bad, "--save", tmp_path / "a.rrd"), "bad.db3")
    one_line_error(otpviz("live", "--playback", tmp_path / "x.txt", "--save", tmp_path / "a.rrd"), "x.txt")
    one_line_error(otpviz("live", "--playback", BUNDLED, "--save", BUNDLED.with_suffix(".json"), "--force"), ".rrd")
    one_line_error(otpviz("live", "--playback", BUNDLED, "--memory-limit", "lots", "--save", tmp_path / "a.rrd"),
                   "--memory-limit", "2GB")
    one_line_error(otpviz("live", "--loop", "--save", tmp_path / "a.rrd"), "--loop", "--playback")
    assert not list(tmp_path.glob("*.rrd")) and not list(tmp_path.glob(".*"))
