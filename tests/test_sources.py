"""Sources: real .db3 files written by pyrealsense2 and read back, the synthetic renderer and its
noise model, annotations, and the errors users see."""

import json
import subprocess
import sys

import numpy as np
import pytest

from otpviz.evaluation.datasets import DataError
from otpviz.evaluation.recordings import TRUTH_REPLAYS, EvalSink
from otpviz.geometry import CameraMount, Intrinsics, project
from otpviz.prediction.configs import CONFIGS
from otpviz.session import build_session, run
from otpviz.sources import body as B
from otpviz.sources.annotations import read_annotation, write_annotation
from otpviz.sources.realsense import LiveSource, RecordingSource, RecordingWriter, SourceError
from otpviz.sources.synthetic import (RENDER_AFTER_TRANSFER_S, MeshBuilder, NoiseModel, Renderer, body_mesh, hand_center,
                                     scenario_motion, write_recording)

SMALL = Intrinsics.d435_depth(424, 240)


def write_random(path, n=12, color=True, intr=SMALL, seed=0):
    rng = np.random.default_rng(seed)
    depth = [rng.integers(0, 6000, (intr.height, intr.width), dtype=np.uint16) for _ in range(n)]
    colors = [rng.integers(0, 255, (intr.height, intr.width, 3), dtype=np.uint8) for _ in range(n)]
    stamps = [12.5 + k / 30 for k in range(n)]
    with RecordingWriter(path, intr, 30, depth_scale=0.00025, color=color) as w:
        for k in range(n):
            w.write(depth[k], stamps[k], 100 + k, colors[k] if color else None)
    return depth, colors, stamps


def test_db3_round_trip_is_exact(tmp_path):
    path = tmp_path / "r.db3"
    intr = Intrinsics(424, 240, 211.0, 212.0, 210.3, 119.8, "brown_conrady", (0.01, -0.02, 0.0, 0.0, 0.003))
    depth, colors, stamps = write_random(path, intr=intr)
    with RecordingSource(path) as src:
        frames = list(src)
        assert src.depth_scale == pytest.approx(0.00025, rel=1e-6)
        got = src.intrinsics
    assert [f.frame_number for f in frames] == list(range(100, 112))
    for k, f in enumerate(frames):
        np.testing.assert_array_equal(f.depth, depth[k])
        np.testing.assert_array_equal(f.color, colors[k])
        assert f.timestamp_s == pytest.approx(stamps[k], abs=1e-6)
        np.testing.assert_allclose(f.depth_to_color, np.eye(4))
    assert got.model == "brown_conrady"
    np.testing.assert_allclose([got.fx, got.fy, got.ppx, got.ppy], [211.0, 212.0, 210.3, 119.8], rtol=1e-6)
    np.testing.assert_allclose(got.coeffs, intr.coeffs, atol=1e-7)


#: a D435's native color stream: its own intrinsics, 15 mm beside the depth camera, turned 1 degree
COLOR_INTR = Intrinsics(320, 180, 228.0, 229.0, 161.5, 90.2)
DEPTH_TO_COLOR = np.eye(4)
DEPTH_TO_COLOR[:3, :3] = [[np.cos(0.01745), 0.0, np.sin(0.01745)], [0.0, 1.0, 0.0], [-np.sin(0.01745), 0.0, np.cos(0.01745)]]
DEPTH_TO_COLOR[:3, 3] = [0.0148, 0.0002, 0.0004]


def write_unaligned(path, n=6, seed=0):
    rng = np.random.default_rng(seed)
    colors = [rng.integers(0, 255, (COLOR_INTR.height, COLOR_INTR.width, 3), dtype=np.uint8) for _ in range(n)]
    with RecordingWriter(path, SMALL, 30, color_intrinsics=COLOR_INTR, depth_to_color=DEPTH_TO_COLOR) as w:
        for k in range(n):
            w.write(rng.integers(0, 6000, (SMALL.height, SMALL.width), dtype=np.uint16), k / 30, k, colors[k])
    return colors


def test_unaligned_color_keeps_its_intrinsics_and_extrinsics(tmp_path):
    path = tmp_path / "native.db3"
    colors = write_unaligned(path)
    with RecordingSource(path) as src:
        frames = list(src)
    assert len(frames) == len(colors)
    for f, c in zip(frames, colors):
        np.testing.assert_array_equal(f.color, c)
        assert (f.color_intrinsics.width, f.color_intrinsics.height) == (320, 180)
        np.testing.assert_allclose([f.color_intrinsics.fx, f.color_intrinsics.ppy], [228.0, 90.2], rtol=1e-6)
        np.testing.assert_allclose(f.depth_to_color, DEPTH_TO_COLOR, atol=1e-6)
    with RecordingWriter(tmp_path / "bad.db3", SMALL, 30, color_intrinsics=COLOR_INTR) as w:
        with pytest.raises(ValueError, match="320x180"):
            w.write(np.zeros((240, 424), np.uint16), 0.0, 0, np.zeros((240, 424, 3), np.uint8))


def test_legacy_ros1_bag_plays_back(tmp_path):
    from rosbag1_writer import write_realsense_bag

    rng = np.random.default_rng(1)
    depth = [rng.integers(0, 5000, (240, 424), dtype=np.uint16) for _ in range(12)]
    stamps = [3.0 + k / 30 for k in range(12)]
    path = tmp_path / "legacy.bag"
    write_realsense_bag(str(path), depth, stamps, SMALL, depth_scale=0.001)
    with RecordingSource(path) as src:
        frames = list(src)
        assert src.depth_scale == pytest.approx(0.001, rel=1e-6)
        assert (src.intrinsics.width, src.intrinsics.height) == (424, 240)
        assert src.intrinsics.fx == pytest.approx(SMALL.fx, rel=1e-6)
    assert [f.frame_number for f in frames] == list(range(12))
    assert all(np.array_equal(f.depth, depth[k]) for k, f in enumerate(frames))
    np.testing.assert_allclose([f.timestamp_s for f in frames], stamps, atol=1e-6)


def test_playback_is_deterministic_and_complete(tmp_path):
    path = tmp_path / "d.db3"
    write_random(path, n=30, color=False)
    runs = []
    for _ in range(4):
        with RecordingSource(path) as src:
            runs.append([(f.frame_number, f.timestamp_s, int(f.depth[5, 7])) for f in src])
    assert all(r == runs[0] for r in runs) and len(runs[0]) == 30


def test_realtime_playback_is_paced(tmp_path):
    import time

    path = tmp_path / "p.db3"
    write_random(path, n=15, color=False)
    t0 = time.perf_counter()
    with RecordingSource(path, realtime=True) as src:
        n = len(list(src))
    assert n == 15 and time.perf_counter() - t0 >= 14 / 30 * 0.9


def test_a_pacer_holds_items_to_their_stamps_and_lets_late_ones_go():
    """Recordings and reports played as a camera share one pacer: items come no sooner than
    their stamps say (s after the first), and an item already late is not held at all."""
    import time

    from otpviz.sources.pacing import Pacer

    pacer, t0 = Pacer(), time.perf_counter()
    for stamp in (10.0, 10.05, 10.1):
        pacer.wait(stamp)
        assert time.perf_counter() - t0 >= stamp - 10.0 - 1e-3
    time.sleep(0.2)  # a slow consumer: the next stamp is long past
    before = time.perf_counter()
    pacer.wait(10.15)
    assert time.perf_counter() - before < 0.05


@pytest.mark.parametrize(
    "content, message",
    [(b"", "empty file"), (b"this is not sqlite" * 10, "cannot be read"), (None, "no such file")],
)
def test_bad_recordings_are_clear_errors(tmp_path, content, message):
    path = tmp_path / "bad.db3"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(SourceError, match=message) as err:
        RecordingSource(path).__enter__()
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_truncated_and_wrong_extension(tmp_path):
    good = tmp_path / "g.db3"
    write_random(good, n=10)
    cut = tmp_path / "cut.db3"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 3])
    with pytest.raises(SourceError, match="cut.db3"):
        with RecordingSource(cut) as src:
            list(src)
    other = tmp_path / "x.mp4"
    other.write_bytes(b"00")
    with pytest.raises(SourceError, match="expected .db3 or .bag"):
        RecordingSource(other).__enter__()


def test_recording_without_depth_is_refused(tmp_path):
    import pyrealsense2 as rs

    path = tmp_path / "color_only.db3"
    dev = rs.software_device()
    sensor = dev.add_sensor("RGB Camera")
    vs = rs.video_stream()
    vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = rs.stream.color, 0, 0, 64, 48, 30, 3, rs.format.rgb8
    vs.intrinsics = Intrinsics.d435_depth(64, 48).to_rs()
    profile = sensor.add_video_stream(vs)
    rec = rs.recorder(str(path), dev)
    q = rs.frame_queue(4)
    sensor.open(profile)
    sensor.start(q)
    f = rs.software_video_frame()
    f.pixels, f.stride, f.bpp, f.timestamp, f.frame_number = np.zeros((48, 64, 3), np.uint8), 64 * 3, 3, 1.0, 0
    f.domain, f.profile = rs.timestamp_domain.hardware_clock, profile.as_video_stream_profile()
    sensor.on_video_frame(f)
    sensor.stop()
    sensor.close()
    del rec
    with pytest.raises(SourceError, match="no depth stream"):
        RecordingSource(path).__enter__()


@pytest.mark.slow
def test_no_camera_is_a_clear_error():
    import pyrealsense2 as rs

    if len(rs.context().query_devices()) > 0:
        pytest.skip("a RealSense camera is connected")
    with pytest.raises(SourceError, match="no RealSense camera connected"):
        LiveSource().__enter__()
    proc = subprocess.run([sys.executable, "-m", "otpviz", "live", "--save", "/tmp/never.rrd", "--force"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and proc.stderr.strip().startswith("otpviz: error: no RealSense camera")
    assert len(proc.stderr.strip().splitlines()) == 1


def test_renderer_matches_the_pinhole_model():
    tilt = 12.0
    mount = CameraMount(position_m=(0.0, 0.0, 1.2), tilt_deg=tilt)
    r = Renderer(SMALL, mount, wall_y_m=2.5)
    depth, color = r.render(_empty_body())
    # rays that hit the wall (robot y = 2.5, its face at 2.5): z_cam = 2.5 / (cos t - ry sin t)
    from otpviz.geometry import ray_table

    rays = ray_table(SMALL)
    t = np.radians(tilt)
    expected = 2.5 / (np.cos(t) - rays[..., 1] * np.sin(t))
    height = 1.2 - expected * (rays[..., 1] * np.cos(t) + np.sin(t))  # robot z where the ray meets the wall
    hits_wall = (height > 0.05) & (height < 2.9)
    np.testing.assert_allclose(depth[hits_wall], expected[hits_wall], rtol=1e-4)
    assert color.shape == (240, 424, 3) and color.dtype == np.uint8


def _one_cast(r: Renderer, mesh: MeshBuilder, room: MeshBuilder) -> np.ndarray:
    """Camera z of the nearest hit of every pixel's ray against body and room at once (0: none)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for v, t, _ in (mesh.arrays(), room.arrays()):
        scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(t))
    z = scene.cast_rays(o3d.core.Tensor(r._rays))["t_hit"].numpy().astype(float)
    return np.where(np.isfinite(z), z, 0.0)


def test_the_body_window_loses_no_pixel_of_the_body():
    # the renderer casts the room once and the body only inside its projected bounding box
    m = scenario_motion("standing", 30.0, seed=2)
    r = Renderer(SMALL, m.mount, wall_y_m=7.0)
    room = MeshBuilder()
    room.box((0.0, 2.5, -0.05), (12.0, 14.0, 0.1), r.FLOOR)
    room.box((0.0, 7.05, 1.5), (12.0, 0.1, 3.0), r.WALL)
    far, near = m.joints[0], m.joints[-1]
    beside = near + np.array([0.7, 0.0, 0.0])  # cut by the image's right edge
    behind = near - np.array([0.0, near[B.CHEST, 1] - m.mount.position_m[1] + 0.1, 0.0])  # partly behind the lens
    for joints in (far, near, beside, behind):
        mesh = body_mesh(joints)
        depth, _ = r.render(mesh)
        np.testing.assert_array_equal(depth, _one_cast(r, mesh, room))


def _empty_body():
    m = MeshBuilder()
    m.sphere(np.array([0.0, -5.0, -5.0]), 0.01, 0)  # out of view: the room alone
    return m


def test_ground_truth_hand_pixel_lies_on_the_hand():
    m = scenario_motion("standing", 30.0, seed=1)
    r = Renderer(SMALL, m.mount)
    for k in (0, len(m.t) // 2, len(m.t) - 1):
        depth, color = r.render(body_mesh(m.joints[k]))
        hand_cam = m.mount.to_camera(hand_center(m.joints[k]))
        u, v = (int(round(c)) for c in project(SMALL, hand_cam))
        assert 0 <= u < 424 and 0 <= v < 240
        assert abs(depth[v, u] - hand_cam[2]) < 0.06  # the surface of a 4.5 cm palm sphere
        np.testing.assert_array_less(np.abs(color[v, u].astype(float) - B.PART_COLORS[B.SKIN]), 130)


def test_noise_statistics_match_the_model():
    rng = np.random.default_rng(0)
    model = NoiseModel(edge_hole_prob=0.0, flying_prob=0.0, invalid_band=False)
    for z in (0.8, 1.5, 3.0):
        clean = np.full((240, 424), z)
        noisy = model.apply(clean, SMALL.fx, rng)
        sigma = model.sigma_m(np.array(z), SMALL.fx)
        assert np.std(noisy - clean) == pytest.approx(sigma, rel=0.1)
    # holes at depth edges and the left band
    step = np.full((240, 424), 2.0)
    step[:, 200:] = 1.0
    noisy = NoiseModel().apply(step, SMALL.fx, rng)
    assert (noisy[:, 199:201] == 0).mean() > 0.4  # edge pixels lose their depth half the time
    band = int(SMALL.fx * 0.05 / 2.0)
    assert np.all(noisy[:, : band - 1] == 0) and (noisy[:, band + 2 : 190] > 0).mean() > 0.99


@pytest.mark.slow
def test_synth_writes_a_recording_that_plays_back_with_its_ground_truth(tmp_path):
    m = scenario_motion("standing", 30.0, seed=3)
    m.t, m.joints = m.t[:20], m.joints[:20]
    out = tmp_path / "s.db3"
    sidecar = write_recording(m, out, SMALL, 30, seed=3)
    assert sidecar["n_frames"] == 20 and len(sidecar["hand_truth"]) == 20
    with RecordingSource(out) as src:
        frames = list(src)
    assert [f.frame_number for f in frames] == list(range(20))
    np.testing.assert_allclose([f.timestamp_s for f in frames], m.t, atol=1e-6)
    ann = read_annotation(out)
    np.testing.assert_allclose(ann.truth_at(frames[5].timestamp_s), hand_center(m.joints[5]), atol=1e-4)
    assert ann.mount.position_m == m.mount.position_m
    # the same seed renders the same frames
    out2 = tmp_path / "s2.db3"
    write_recording(m, out2, SMALL, 30, seed=3)
    with RecordingSource(out2) as src:
        again = list(src)
    assert all(np.array_equal(a.depth, b.depth) for a, b in zip(frames, again))


@pytest.mark.slow
def test_synth_from_a_dataset_skeleton(dev_set, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "otpviz", "synth", "--motion", str(dev_set / "motion_normal_1_skeleton.npz"),
         "-o", str(tmp_path / "m1.db3"), "--fps", "15"],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((tmp_path / "m1.json").read_text())
    src = json.loads((dev_set / "motion_normal_1.json").read_text())
    assert meta["transfer_time"] == pytest.approx(src["transfer_time"])
    assert np.linalg.norm(np.subtract(meta["reference_otp"], src["reference_otp"])) < 0.1
    assert meta["n_frames"] == len(meta["hand_truth"]) and meta["fps"] == 15
    # rendered up to half a second after the transfer, not while the person walks on out of view
    last_t = meta["hand_truth"][-1][0]
    assert src["transfer_time"] + RENDER_AFTER_TRANSFER_S - 1 / 15 < last_t <= src["transfer_time"] + RENDER_AFTER_TRANSFER_S + 1e-6


def test_paper_suite_lists_19_recordings():
    assert len(B.PAPER_SUITE) == 19
    assert all(name in B.SCENARIOS for name in B.PAPER_SUITE)
    assert B.SCENARIOS["normal"].height_m == 1.7 and B.SCENARIOS["tall"].height_m == 1.9


@pytest.mark.parametrize("name", list(B.SCENARIOS))
def test_every_scenario_reaches_its_reference(name):
    m = scenario_motion(name, 30.0, seed=0)
    k = int(np.searchsorted(m.t, m.transfer_time - 1e-6))
    assert np.linalg.norm(hand_center(m.joints[k]) - m.reference_otp) < 1e-9
    assert 0.6 < m.reference_otp[2] < 1.5 and 0.2 < m.reference_otp[1] < 1.0
    assert np.isfinite(m.joints).all()


def test_annotations_round_trip_and_missing_keys(tmp_path):
    rec = tmp_path / "mine.db3"
    rec.write_bytes(b"x")
    mount = CameraMount(position_m=(0.0, 0.1, 1.25), tilt_deg=8.0)
    write_annotation(rec, [0.1, 0.6, 1.0], 2.5, [0.0, 1.3, 1.3], mount, scenario="test", hand="left")
    ann = read_annotation(rec)
    assert ann.mount == mount and ann.transfer_time == 2.5 and ann.scenario == "test" and ann.hand == "left"
    np.testing.assert_allclose(ann.reference_otp, [0.1, 0.6, 1.0])
    with pytest.raises(DataError, match="--force"):
        write_annotation(rec, [0, 0, 0], 1.0, [0, 1, 1], mount)
    meta = json.loads((tmp_path / "mine.json").read_text())
    (tmp_path / "mine.json").write_text(json.dumps(meta | {"hand": "both"}))
    with pytest.raises(DataError, match="mine.json: 'hand' must be right, left or any"):
        read_annotation(rec)
    del meta["camera"]
    (tmp_path / "mine.json").write_text(json.dumps(meta))
    with pytest.raises(DataError, match="camera"):
        read_annotation(rec)
    del meta["reference_otp"]
    (tmp_path / "mine.json").write_text(json.dumps(meta))
    with pytest.raises(DataError, match="reference_otp"):
        read_annotation(rec)


@pytest.mark.slow
def test_synth_cli_errors(tmp_path):
    def run(*args):
        return subprocess.run([sys.executable, "-m", "otpviz", "synth", *args], capture_output=True, text=True, timeout=120)

    for args, msg in [
        (["--scenario", "nope", "-o", str(tmp_path / "a.db3")], "unknown scenario"),
        (["--scenario", "standing", "-o", str(tmp_path / "a.bag")], ".db3"),
        (["--scenario", "standing", "--motion", "x.npz", "-o", str(tmp_path / "a.db3")], "exactly one"),
        (["--scenario", "standing", "-o", str(tmp_path / "a.db3"), "--resolution", "999x1"], "resolution"),
        (["--motion", str(tmp_path / "missing_skeleton.npz"), "-o", str(tmp_path / "a.db3")], "no such file"),
    ]:
        proc = run(*args)
        assert proc.returncode != 0 and msg in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


@pytest.mark.slow
def test_a_dev_render_end_to_end(dev_set, tmp_path, otpviz):
    """A real approach motion rendered, then depth -> body and hand trackers -> extended, scored
    against the render's ground truth (hand, its visibility, chest) and the dataset's OTP."""
    out = tmp_path / "m0.db3"
    proc = otpviz("synth", "--motion", dev_set / "motion_normal_0_skeleton.npz", "-o", out)
    assert proc.returncode == 0, proc.stderr
    meta = json.loads(out.with_suffix(".json").read_text())
    assert len(meta["hand_visible"]) == len(meta["chest_truth"]) == meta["n_frames"]
    proc = otpviz("eval", out, "-c", "extended", "--json", tmp_path / "e.json")
    assert proc.returncode == 0, proc.stderr
    assert "hand in view:" in proc.stdout and "chest: error median" in proc.stdout
    result = json.loads((tmp_path / "e.json").read_text())
    tr = result["tracking"]
    assert tr["visible_frames"] > 60 and tr["lost_visible_frames"] <= 0.12 * tr["visible_frames"]
    assert tr["reach_frames"] == 30 and tr["reach_lost_frames"] <= 3
    assert tr["reach_error_median_m"] < 0.03 and tr["body_error_median_m"] < 0.07
    ext = result["configs"]["extended"]
    assert ext["end_15cm"] == 1.0 and ext["lead"]["0.2"]["in_15cm"] == 1.0
    assert "where the chain loses" in proc.stdout
    assert set(result["truth_replays"]) == set(TRUTH_REPLAYS)
    assert all(set(per) == {"extended"} for per in result["truth_replays"].values())


@pytest.mark.slow
def test_truth_replays_reproduce_the_session_then_swap_in_the_truth(dev_set, tmp_path, otpviz):
    """Replayed with what the trackers gave, the predictors score as they did in the session;
    with the true hand, a walking reach ends on the true hand."""
    out = tmp_path / "m3.db3"
    assert otpviz("synth", "--motion", dev_set / "motion_normal_3_skeleton.npz", "-o", out).returncode == 0
    configs = [CONFIGS["extended"], CONFIGS["learned"], CONFIGS["fix+lin+tf"]]
    ann = read_annotation(out)
    sink = EvalSink([c.name for c in configs], transfer_time=ann.transfer_time)
    with RecordingSource(out) as source:
        run(source, build_session(configs, ann), [sink])
    session = sink.scores(out.stem, ann.reference_otp, ann.transfer_time)
    replayed = sink.replay(ann, configs, "tracked", "tracked", "tracked")
    for c in session:  # the lost frames coasted through in both
        a, b = session[c], replayed[c]
        assert (a.end_time, a.end_lag_s, a.lead, a.convergence, a.spread_hits) == (
            b.end_time, b.end_lag_s, b.lead, b.convergence, b.spread_hits), c
        np.testing.assert_array_equal(a.end_error, b.end_error)
        np.testing.assert_array_equal(a.max_error, b.max_error)
    tracked = np.isfinite(np.array(sink.hand)).all(axis=1)
    trace = replayed["extended"].trace
    assert 0 < (~tracked).sum() and len(trace.t) == sink.frames
    held = [k for k in np.flatnonzero(~tracked) if trace.first is not None and trace.first < k]
    assert held and all(np.array_equal(trace.integrated[k], trace.integrated[k - 1]) for k in held)
    true_hand = sink.replay(ann, configs, *TRUTH_REPLAYS["true hand"])["extended"]
    k = int(np.flatnonzero(np.isclose(sink.times, true_hand.end_time))[0])
    np.testing.assert_allclose(true_hand.end_error, np.abs(np.array(sink.hand_truth[k]) - ann.reference_otp))
    assert not np.allclose(true_hand.end_error, session["extended"].end_error)
    every = sink.replay(ann, configs, *TRUTH_REPLAYS["no tracker"])["extended"]
    assert len(every.trace.t) == sink.frames
    # where the sidecar says the hand cannot be seen, even a perfect tracker has nothing to feed
    assert 0 < sink.seeable.count(False) == sink.hidden
    sink.seeable = [True] * sink.frames
    visible = sink.replay(ann, configs, *TRUTH_REPLAYS["truth where visible"])["extended"].trace
    np.testing.assert_array_equal(visible.integrated, every.trace.integrated)
    hidden = range(visible.first + 3, visible.first + 8)
    for k in hidden:
        sink.seeable[k] = False
    held = sink.replay(ann, configs, *TRUTH_REPLAYS["truth where visible"])["extended"].trace
    assert all(np.array_equal(held.integrated[k], held.integrated[hidden[0] - 1]) for k in hidden)
    assert not np.array_equal(held.integrated[hidden[-1] + 1], held.integrated[hidden[0] - 1])
    sink.seeable[0] = None  # visibility unknown: no replay that needs it
    assert sink.replay(ann, configs, *TRUTH_REPLAYS["truth where visible"]) is None
    sink.chest_truth[5] = np.full(3, np.nan)  # no truth at a frame: no replay that needs it
    assert sink.replay(ann, configs, *TRUTH_REPLAYS["true chest"]) is None
    assert sink.replay(ann, configs, *TRUTH_REPLAYS["true hand"]) is not None


def test_per_frame_ground_truth_in_sidecars(tmp_path):
    rec = tmp_path / "r.db3"
    rec.write_bytes(b"x")
    base = {"robot_position": [0, 0, 1.1], "human_initial_position": [0, 2, 1.3], "reference_otp": [0, 1, 1],
            "transfer_time": 1.0, "camera": {"position_m": [0, 0, 1.1], "tilt_deg": 5.0},
            "hand_truth": [[0.0, 0, 1.5, 0.9], [0.0333, 0, 1.4, 0.9]], "chest_truth": [[0.0, 0, 2, 1.3], [0.0333, 0, 1.9, 1.3]]}
    rec.with_suffix(".json").write_text(json.dumps(dict(base, hand_visible=[True, False])))
    ann = read_annotation(rec)
    assert ann.visible_at(0.0) is True and ann.visible_at(0.0333) is False and ann.visible_at(5.0) is None
    np.testing.assert_allclose(ann.chest_at(0.0333), [0, 1.9, 1.3])
    assert ann.chest_at(0.5) is None
    for bad in (dict(base, hand_visible=[True]), dict(base, hand_visible=[1, 0]),
                dict(base, chest_truth=[[0.1, 0, 0, 0], [0.0, 0, 0, 0]])):
        rec.with_suffix(".json").write_text(json.dumps(bad))
        with pytest.raises(DataError, match="r.json"):
            read_annotation(rec)
