"""The hand tracker on analytic depth scenes (exact ray casting through a pinhole)."""

import math
import threading
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from otpviz.geometry import CameraMount, Intrinsics, column_medians, deproject_pixel, project, ray_table
from otpviz.sources.analytic import DEPTH_SCALE, Scene, depth_frame, person_scene
from otpviz.tracking.hand import TrackerConfig, locate_hand, locate_hand_reference
from otpviz.tracking.init import AsyncInitializer, DepthInitializer, InitError, Initializer, InitJob, PixelInitializer
from otpviz.tracking.tracker import HandTracker
from otpviz.types import Frame, TrackStatus
from scenes import forearm

VGA = Intrinsics.d435_depth(640, 480)
SMALL = Intrinsics.d435_depth(424, 240)
POSES = [np.array(p) for p in ([0.15, 0.05, 1.0], [0.25, 0.1, 1.2], [0.0, 0.15, 0.8], [0.3, -0.1, 1.3])]


def units(hand, intr):
    return np.round(person_scene(hand, hand_radius_m=0.04).render(intr) / DEPTH_SCALE).astype(np.uint16)


def reach_frames(intr, n=15, speed_mps=2.0, fps=30.0):
    """A hand moving at ``speed_mps`` towards the camera and across, frame by frame."""
    direction = np.array([-0.6, 0.1, -0.8])
    direction /= np.linalg.norm(direction)
    start = np.array([0.35, 0.05, 1.3])
    for k in range(n):
        t = k / fps
        hand = start + direction * speed_mps * t
        yield hand, depth_frame(person_scene(hand, hand_radius_m=0.04).render(intr), intr, t, k)


@pytest.mark.parametrize("intr", [VGA, SMALL], ids=["640x480", "424x240"])
@pytest.mark.parametrize("k", range(len(POSES)))
def test_fast_path_finds_hand_center(intr, k):
    hand = POSES[k]
    est = locate_hand(units(hand, intr), DEPTH_SCALE, intr, hand + [0.03, 0.02, -0.05], TrackerConfig())
    assert np.linalg.norm(est.position - hand) < 0.01
    # every intermediate is returned, and they are consistent
    assert len(est.region) > len(est.boundary) > 0
    assert np.linalg.norm(est.seed - hand) < 0.1 and np.linalg.norm(est.approx - hand) < 0.05
    assert np.all(np.linalg.norm(est.region - est.seed, axis=1) < TrackerConfig().region_radius_m)


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(range(len(POSES))), st.floats(-0.12, 0.12), st.floats(-0.12, 0.12), st.floats(-0.12, 0.12),
       st.sampled_from(["VGA", "SMALL"]))
def test_the_near_first_seed_search_finds_what_the_whole_window_finds(k, dx, dy, dz, res):
    """The seed is searched near the guess first; taken from there, it is the one the whole
    search window gives, wherever the guess lies within 20 cm of the hand. (With a 1 cm near window taken up to 30 cm
    away, this fails.)"""
    import otpviz.tracking.hand as H

    intr = VGA if res == "VGA" else SMALL
    depth, guess = units(POSES[k], intr), POSES[k] + [dx, dy, dz]

    def seed_and_hand():
        try:
            est = locate_hand(depth, DEPTH_SCALE, intr, guess, TrackerConfig())
            return est.seed.tolist(), est.position.tolist()
        except H.TrackingFailure as exc:
            return str(exc)

    near = seed_and_hand()
    found = H.NEAR_FOUND_M
    try:
        H.NEAR_FOUND_M = 0.0  # nothing is near enough: always the whole window
        whole = seed_and_hand()
    finally:
        H.NEAR_FOUND_M = found
    assert near == whole


@pytest.mark.parametrize("z_m", [0.45, 0.6, 0.9])
def test_a_close_hand_is_located_on_every_few_pixels_as_on_every_pixel(z_m):
    """A close hand's window is worked on every s-th pixel, s = ceil(2 fx r / z / span): the
    hand is where every pixel puts it, from about s² times fewer points."""
    from otpviz.tracking.hand import region_step

    cfg, every = TrackerConfig(), TrackerConfig(max_region_span_px=0)
    hand = np.array([0.1, 0.05, z_m])
    depth, guess = units(hand, VGA), hand + [0.02, 0.01, -0.03]
    stepped, full = (locate_hand(depth, DEPTH_SCALE, VGA, guess, c) for c in (cfg, every))
    z_seed = float(stepped.seed[2])  # the step is set at the seed's depth
    step = region_step(VGA, cfg, z_seed)
    assert step == math.ceil(2 * VGA.fx * cfg.region_radius_m / z_seed / cfg.max_region_span_px) >= 2
    assert region_step(VGA, every, z_seed) == 1
    assert np.linalg.norm(stepped.position - hand) < 0.01
    assert np.linalg.norm(stepped.position - full.position) < 0.01
    assert 0.5 < len(full.region) / len(stepped.region) / step**2 < 2.0


@pytest.mark.parametrize("k", range(len(POSES)))
def test_fast_and_reference_paths_agree(k):
    hand = POSES[k]
    depth = units(hand, VGA)
    fast = locate_hand(depth, DEPTH_SCALE, VGA, hand + [0.03, 0.02, -0.05], TrackerConfig())
    ref = locate_hand_reference(depth, DEPTH_SCALE, VGA, hand + [0.03, 0.02, -0.05], TrackerConfig())
    assert np.linalg.norm(fast.position - ref.position) < 0.01
    assert np.linalg.norm(ref.position - hand) < 0.01


def forearm_scene(end, covered=False):
    """(shoulder, elbow, cover, VGA depth units) of :func:`scenes.forearm`."""
    shoulder, elbow, cover, scene = forearm(end, covered)
    return shoulder, elbow, cover, np.round(scene.render(VGA) / DEPTH_SCALE).astype(np.uint16)


@pytest.mark.parametrize("k", range(len(POSES)))
def test_tracking_walks_down_a_plain_forearm_to_its_end(k):
    """No hand sphere to find: a capsule forearm whose two parallel edges give the same boundary
    counts all along. From a seed 10 cm up the arm, the tracker must move to the arm's end."""
    end = POSES[k]
    shoulder, elbow, _, depth = forearm_scene(end)
    up_the_arm = (elbow - end) / np.linalg.norm(elbow - end)
    position = end + 0.10 * up_the_arm
    for _ in range(5):
        position = locate_hand(depth, DEPTH_SCALE, VGA, position, TrackerConfig()).position
    assert np.linalg.norm(position - end) < 0.015


def test_a_region_running_on_behind_a_nearer_surface_says_where():
    """A forearm whose end is covered by something 25 cm nearer the camera (the other arm, the
    torso): the region's points next to it are ``behind``, on the arm where the cover's
    silhouette crosses it; the same arm in the open has none."""
    end = np.array([0.05, 0.10, 1.3])
    shoulder, elbow, _, open_arm = forearm_scene(end)
    _, _, cover, covered = forearm_scene(end, covered=True)
    seed = end + 0.12 * (elbow - end) / np.linalg.norm(elbow - end)
    est = locate_hand(covered, DEPTH_SCALE, VGA, seed, TrackerConfig())
    assert len(est.behind) > 0
    # on the arm, where it meets the cover's silhouette: within the cover's radius of its axis
    ray = cover / np.linalg.norm(cover)
    off_axis = np.linalg.norm(est.behind - np.outer(est.behind @ ray, ray), axis=1)
    assert np.all(est.behind[:, 2] > cover[2] + 0.15) and np.median(off_axis) < 0.09
    assert len(locate_hand(open_arm, DEPTH_SCALE, VGA, seed, TrackerConfig()).behind) == 0


def test_follows_hand_at_2_mps_at_30_fps():
    tracker = HandTracker(mount=CameraMount())
    errors = []
    for hand, frame in reach_frames(SMALL):
        for obs in tracker.process(frame):
            assert obs.status is not TrackStatus.LOST, obs.reason
            errors.append(np.linalg.norm(obs.position - hand))
    assert len(errors) == 15 and max(errors) < 0.015 and np.median(errors) < 0.01
    assert tracker.stats.lost == 0


def test_velocity_and_robot_frame():
    mount = CameraMount(position_m=(0.0, 0.05, 1.2), tilt_deg=15.0)
    tracker = HandTracker(mount=mount)
    obs = [o for _, f in reach_frames(SMALL, n=8) for o in tracker.process(f)]
    v = np.array([o.velocity for o in obs[3:]])
    assert np.all(np.abs(np.linalg.norm(v, axis=1) - 2.0) < 0.4)  # m/s, from successive positions
    for o in obs:
        np.testing.assert_allclose(o.position_robot, mount.to_robot(o.position))
    np.testing.assert_allclose(obs[-1].velocity_robot, mount.rotation @ obs[-1].velocity)


def test_camera_mount_closed_form():
    m = CameraMount(position_m=(0.0, 0.0, 1.1), tilt_deg=30.0)
    np.testing.assert_allclose(m.to_robot([0, 0, 1.0]), [0, np.cos(np.pi / 6), 1.1 - 0.5], atol=1e-12)
    np.testing.assert_allclose(m.to_robot([1.0, 0, 0]), [1.0, 0, 1.1], atol=1e-12)  # camera right = robot +x
    np.testing.assert_allclose(m.to_robot([0, 1.0, 0]), [0, -0.5, 1.1 - np.cos(np.pi / 6)], atol=1e-12)
    p = np.array([0.3, -0.2, 1.7])
    np.testing.assert_allclose(m.to_camera(m.to_robot(p)), p, atol=1e-12)
    np.testing.assert_allclose(m.rotation @ m.rotation.T, np.eye(3), atol=1e-12)


def test_distortion_is_honoured():
    import pyrealsense2 as rs

    distorted = Intrinsics(640, 480, 383.0, 383.0, 318.2, 241.7, "brown_conrady", (0.15, 0.05, 0.002, -0.001, 0.0))
    ri = distorted.to_rs()
    for u, v in [(0, 0), (639, 479), (100, 400), (320, 240)]:
        np.testing.assert_allclose(deproject_pixel(distorted, u, v, 1.3), rs.rs2_deproject_pixel_to_point(ri, [u, v], 1.3), atol=1e-6)
    hand = np.array([0.45, 0.25, 1.0])  # off-axis, where distortion is large
    depth = units(hand, distorted)
    est = locate_hand(depth, DEPTH_SCALE, distorted, hand + [0.03, 0.02, -0.05], TrackerConfig())
    assert np.linalg.norm(est.position - hand) < 0.01
    undistorted = Intrinsics(640, 480, 383.0, 383.0, 318.2, 241.7)
    wrong = locate_hand(depth, DEPTH_SCALE, undistorted, hand + [0.03, 0.02, -0.05], TrackerConfig())
    assert np.linalg.norm(wrong.position - hand) > 0.012  # ignoring the model would be visible
    uv = project(distorted, hand)
    assert abs(uv[0] - rs.rs2_project_point_to_pixel(ri, list(hand))[0]) < 1e-3


def test_depth_initializer_finds_the_extremity_nearest_the_robot():
    hand = np.array([0.2, 0.1, 1.05])
    frame = depth_frame(person_scene(hand, hand_radius_m=0.04).render(VGA), VGA, 0.0, 0)
    found = DepthInitializer(CameraMount()).detect(frame)
    assert np.linalg.norm(found - hand) < 0.05
    tracker = HandTracker(mount=CameraMount())
    (obs,) = tracker.process(frame)
    assert obs.status is TrackStatus.INITIALIZED and obs.events == ("initialized",)
    assert np.linalg.norm(obs.position - hand) < 0.01


def standing_person(mount, right_hand=None, left_hand=(0.25, 1.5, 0.8), y_m=1.5, table=None):
    """A 1.75 m person facing the robot, built in the robot frame (m): torso, head, legs, the
    right arm to ``right_hand`` (None: no right arm in view), the left arm to ``left_hand``;
    optionally a table top, "near" the camera (more pixels than the person) or "beside" the
    person, touching their leg."""
    scene = Scene(wall_z_m=6.0)

    def capsule(a, b, r):
        scene.add_capsule(mount.to_camera(np.array(a, float)), mount.to_camera(np.array(b, float)), r)

    capsule((0, y_m, 0.95), (0, y_m, 1.4), 0.16)
    scene.add_sphere(mount.to_camera(np.array([0, y_m, 1.63])), 0.1)
    for x in (-0.1, 0.1):
        capsule((x, y_m, 0.05), (x, y_m, 0.9), 0.07)
    for side, hand in ((-1, right_hand), (1, left_hand)):
        if hand is not None:
            shoulder = np.array([side * 0.2, y_m, 1.42])
            hand = np.array(hand, float)
            elbow = 0.5 * (shoulder + hand) + [side * 0.04, 0.03, 0.0]
            capsule(shoulder, elbow, 0.045)
            capsule(elbow, hand, 0.04)
    if table == "near":
        for y in np.arange(0.8, 1.1, 0.05):
            capsule((-0.6, y, 0.7), (0.6, y, 0.7), 0.05)
    elif table == "beside":  # touching the person's right leg
        for y in np.arange(y_m - 0.25, y_m + 0.1, 0.05):
            capsule((-0.9, y, 0.7), (-0.12, y, 0.7), 0.05)
    return scene


def test_depth_initializer_finds_a_hanging_hand_at_the_end_of_the_arm():
    """Beside the hip, swung back, the right hand is not the arm's point nearest the robot:
    its end is the arm's lowest point."""
    mount = CameraMount()
    hand = np.array([-0.3, 1.6, 0.75])
    frame = depth_frame(standing_person(mount, right_hand=hand).render(VGA), VGA, 0.0, 0)
    found = mount.to_robot(DepthInitializer(mount).detect(frame))
    assert np.linalg.norm(found - hand) < 0.05
    (obs,) = HandTracker(mount=mount).process(frame)
    assert np.linalg.norm(obs.position_robot - hand) < 0.05


def test_depth_initializer_takes_the_tallest_blob_not_the_biggest():
    mount = CameraMount()
    hand = np.array([-0.1, 1.0, 1.1])  # reaching towards the robot, above the table
    frame = depth_frame(standing_person(mount, right_hand=hand, y_m=2.0, table="near").render(VGA), VGA, 0.0, 0)
    found = mount.to_robot(DepthInitializer(mount).detect(frame))
    assert np.linalg.norm(found - hand) < 0.06, found


def test_depth_initializer_ignores_a_table_joined_to_the_person():
    """A table touching the leg joins the person's blob and sticks out beside them, farther
    from the shoulder than the hand: too big to be an arm."""
    mount = CameraMount()
    hand = np.array([-0.1, 1.0, 1.1])
    frame = depth_frame(standing_person(mount, right_hand=hand, table="beside").render(VGA), VGA, 0.0, 0)
    found = mount.to_robot(DepthInitializer(mount).detect(frame))
    assert np.linalg.norm(found - hand) < 0.06, found


def test_reanchoring_never_swaps_to_the_other_hand():
    """With the right arm out of view, a fresh start may take the left hand, but re-anchoring a
    running track may not: that would swap a drifting track for a wrong one."""
    mount = CameraMount()
    frame = depth_frame(standing_person(mount, left_hand=(0.2, 1.0, 1.1)).render(VGA), VGA, 0.0, 0)
    init = DepthInitializer(mount)
    assert np.linalg.norm(mount.to_robot(init.detect(frame)) - [0.2, 1.0, 1.1]) < 0.06
    assert init.reanchor(frame) is None
    assert PixelInitializer(10, 10).reanchor(frame) is None
    # the other hand hanging at the side is not handing over: no hand, rather than the wrong one
    hanging = depth_frame(standing_person(mount).render(VGA), VGA, 0.0, 0)
    with pytest.raises(InitError, match="no hand in view"):
        init.detect(hanging)
    assert np.linalg.norm(mount.to_robot(DepthInitializer(mount, hand="left").detect(hanging)) - [0.25, 1.5, 0.8]) < 0.06


def test_no_arm_sticking_out_is_no_hand_rather_than_a_guess():
    """Both arms out of view (behind the back): the tracker says lost, it does not track
    the head or a shoulder instead."""
    mount = CameraMount()
    frame = depth_frame(standing_person(mount, left_hand=None).render(VGA), VGA, 0.0, 0)
    with pytest.raises(InitError, match="no hand in view"):
        DepthInitializer(mount).detect(frame)
    (obs,) = HandTracker(mount=mount).process(frame)
    assert obs.status is TrackStatus.LOST and "no hand in view" in obs.reason


def test_a_pixel_initializer_never_pulls_the_track_back_to_its_pixel():
    frames = list(reach_frames(SMALL, n=15))
    u, v = (int(round(c)) for c in project(SMALL, frames[0][0]))
    tracker = HandTracker(initializer=PixelInitializer(u, v), mount=CameraMount())
    out = [(hand, o) for hand, f in frames for o in tracker.process(f)]
    assert all("reanchored" not in o.events for _, o in out)
    assert max(np.linalg.norm(o.position - hand) for hand, o in out[1:]) < 0.03


def test_depth_initializer_without_a_person():
    empty = Frame(np.zeros((240, 424), np.uint16), DEPTH_SCALE, SMALL, 0.0, 0, time.perf_counter())
    with pytest.raises(InitError, match="no person in view"):
        DepthInitializer().detect(empty)


def test_pixel_initializer_and_hole():
    hand = np.array([0.15, 0.05, 1.0])
    frame = depth_frame(person_scene(hand, hand_radius_m=0.04).render(VGA), VGA, 0.0, 0)
    u, v = (int(round(c)) for c in project(VGA, hand))
    p = PixelInitializer(u, v).detect(frame)
    assert np.linalg.norm(p - hand) < 0.05
    frame.depth[v, u] = 0
    with pytest.raises(InitError, match=rf"pixel \({u},{v}\) has no depth"):
        PixelInitializer(u, v).detect(frame)
    with pytest.raises(InitError, match="outside"):
        PixelInitializer(5000, 1).detect(frame)


class ManualInitializer(Initializer):
    """The paper's slow OpenPose step, finished by the test: ``begin`` returns a running job,
    :meth:`finish` completes the latest one with the right answer."""

    name = "manual"

    def __init__(self) -> None:
        self.jobs: list[InitJob] = []

    def begin(self, frame, body=None):
        self.jobs.append(InitJob(frame))
        return self.jobs[-1]

    def finish(self) -> None:
        job = self.jobs[-1]
        job.finish(position=DepthInitializer(CameraMount()).detect(job.frame))


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_async_initializer_catches_up_without_skipping_frames():
    frames = [f for _, f in reach_frames(SMALL, n=30, speed_mps=0.5)]
    init, clock = ManualInitializer(), FakeClock()
    tracker = HandTracker(initializer=init, mount=CameraMount(), buffer_frames=15, clock=clock)
    out = []
    for k, frame in enumerate(frames):
        clock.now = frame.arrival_s = k / 30  # frames arrive at 30 fps
        if k == 11:  # the detector answers 0.367 s after the first frame
            init.finish()
        got = tracker.process(frame)
        assert len(got) == (12 if k == 11 else 0 if k < 11 else 1)
        out.extend(got)
    out.extend(tracker.flush())
    assert [o.frame_number for o in out] == list(range(30))  # every frame once, in order
    assert all(o.status is not TrackStatus.LOST for o in out)
    assert tracker.stats.dropped == 0 and len(init.jobs) == 1
    assert out[0].events == ("initialized",)
    # each buffered frame waited from its arrival to the answer; afterwards there is no queue
    np.testing.assert_allclose([o.delay_ms for o in out[:12]], [(11 - k) / 30 * 1000 for k in range(12)])
    np.testing.assert_allclose([o.queue_ms for o in out[:12]], [(11 - k) / 30 * 1000 for k in range(12)])
    assert all(o.delay_ms == 0.0 for o in out[12:])


def test_async_buffer_overflow_drops_oldest_and_says_so():
    frames = [f for _, f in reach_frames(SMALL, n=12, speed_mps=0.5)]
    init = ManualInitializer()
    tracker = HandTracker(initializer=init, mount=CameraMount(), buffer_frames=4, clock=FakeClock())
    out = []
    for frame in frames:  # all before the detector answers
        out.extend(tracker.process(frame))
    assert out == []
    init.finish()
    out.extend(tracker.flush())
    assert tracker.stats.dropped == 12 - 1 - 4
    assert [o.frame_number for o in out] == [0, 8, 9, 10, 11]
    assert out[0].events == ("buffer_overflow", "initialized")


def test_async_initializer_runs_the_detector_on_a_worker_thread():
    release = threading.Event()

    class Gated(Initializer):
        name = "gated"

        def detect(self, frame, body=None):
            if not release.wait(10):
                raise InitError("never released")
            return np.array([0.1, 0.0, 1.0])

    (_, frame), = list(reach_frames(SMALL, n=1))
    job = AsyncInitializer(Gated()).begin(frame)
    assert not job.done()  # begin returned while the detector waits
    release.set()
    assert job.wait(10) and job.done()
    np.testing.assert_array_equal(job.result(), [0.1, 0.0, 1.0])


def test_track_loss_and_reinitialization_events():
    tracker = HandTracker(mount=CameraMount())
    hand = np.array([0.15, 0.05, 1.0])
    frames = [depth_frame(person_scene(hand, hand_radius_m=0.04).render(SMALL), SMALL, k / 30, k) for k in range(3)]
    blank = Frame(np.zeros((240, 424), np.uint16), DEPTH_SCALE, SMALL, 3 / 30, 3, time.perf_counter())
    after = depth_frame(person_scene(hand, hand_radius_m=0.04).render(SMALL), SMALL, 4 / 30, 4)
    out = [o for f in [*frames, blank, after] for o in tracker.process(f)]
    assert [o.status for o in out] == [TrackStatus.INITIALIZED, TrackStatus.TRACKING, TrackStatus.TRACKING,
                                       TrackStatus.LOST, TrackStatus.INITIALIZED]
    assert out[3].events == ("track_lost",) and "no depth" in out[3].reason
    assert out[4].events == ("reinitialized",)


def test_a_hand_running_into_the_image_edge_is_hidden_not_tracked():
    """A hand moving out of the view at the image's right edge: tracked while clear of it; once
    the mean-shift neighbourhood crosses the edge, HIDDEN (its position kept, so the track goes
    on, but not vouched for: part of the hand is beyond the edge), never TRACKING again."""
    cfg = TrackerConfig()
    hands = [np.array([0.55 + 0.04 * k, 0.05, 1.0]) for k in range(12)]
    frames = [depth_frame(person_scene(h, hand_radius_m=0.04).render(SMALL), SMALL, k / 30, k) for k, h in enumerate(hands)]
    u, v = (int(round(c)) for c in project(SMALL, hands[0]))
    tracker = HandTracker(initializer=PixelInitializer(u, v), mount=CameraMount())
    out = [o for f in frames for o in tracker.process(f)]
    states = []
    for hand, obs in zip(hands, out):
        beyond_px = project(SMALL, hand)[0] + SMALL.fx * cfg.d_ms_m / hand[2] - (SMALL.width - 1)  # > 0: past the edge
        if beyond_px < -3:
            assert obs.seen, obs.reason
            assert np.linalg.norm(obs.position - hand) < 0.02
        elif beyond_px > 3 and obs.status is not TrackStatus.LOST:
            assert obs.status is TrackStatus.HIDDEN and "edge" in obs.reason and obs.position is not None
        states.append(obs.status)
    assert TrackStatus.HIDDEN in states and states.index(TrackStatus.HIDDEN) > 2
    first = states.index(TrackStatus.HIDDEN)
    assert not any(s is TrackStatus.TRACKING for s in states[first:])


def test_a_session_does_not_feed_predictors_a_hidden_hand():
    """HIDDEN frames are coasted through, as lost ones are: a predictor is fed only the hand the
    tracker vouches for."""
    from otpviz.prediction.otp import PredictorConfig
    from otpviz.session import Session

    hands = [np.array([0.55 + 0.04 * k, 0.05, 1.0]) for k in range(12)]
    u, v = (int(round(c)) for c in project(SMALL, hands[0]))
    session = Session(HandTracker(initializer=PixelInitializer(u, v), mount=CameraMount()), [PredictorConfig()], None)
    predictor = session.predictors[PredictorConfig().name]
    fed, coasted = [], []
    update, coast = predictor.update, predictor.coast
    predictor.update = lambda t, *a: (fed.append(t), update(t, *a))[1]
    predictor.coast = lambda t, *a: (coasted.append(t), coast(t, *a))[1]
    out = [sf for k, h in enumerate(hands)
           for sf in session.process(depth_frame(person_scene(h, hand_radius_m=0.04).render(SMALL), SMALL, k / 30, k))]
    hidden = [sf.observation.t for sf in out if sf.observation.status is TrackStatus.HIDDEN]
    assert hidden and set(hidden) <= set(coasted) and not set(hidden) & set(fed)
    assert fed == [sf.observation.t for sf in out if sf.observation.seen]


def test_hand_jump_faster_than_a_human_is_a_loss():
    """...where the initializer cannot say where the hand is now (a fixed pixel never re-anchors)."""
    tracker = HandTracker(config=TrackerConfig(max_speed_mps=6.0), initializer=PixelInitializer(0, 0), mount=CameraMount())
    hand = np.array([0.15, 0.05, 1.0])
    f0 = depth_frame(person_scene(hand, hand_radius_m=0.04).render(SMALL), SMALL, 0.0, 0)
    u, v = (int(round(c)) for c in project(SMALL, hand))
    tracker.initializer = PixelInitializer(u, v)
    assert tracker.process(f0)[0].status is TrackStatus.INITIALIZED
    moved = hand + [0.0, 0.0, -0.25]  # 25 cm in one frame: 7.5 m/s
    f1 = depth_frame(person_scene(moved, hand_radius_m=0.04).render(SMALL), SMALL, 1 / 30, 1)
    (obs,) = tracker.process(f1)
    assert obs.status is TrackStatus.LOST and ("jumped" in obs.reason or "point within" in obs.reason)


def test_a_hand_that_jumps_is_searched_for_on_the_same_frame():
    """A jump faster than a hand moves is a slip of the track or a snap of the hand, and the hand
    is where the initializer finds the end of the arm on that frame: the observation is a
    re-anchor there, not a loss (before: lost, and found on the next frame). So for every way a
    track loses the hand's surface. The person of the paper's setting, reaching towards the
    camera; the hand moves 25 cm across in one frame."""
    hand = np.array([0.2, 0.1, 1.05])
    tracker = HandTracker(config=TrackerConfig(max_speed_mps=6.0), mount=CameraMount())
    (obs,) = tracker.process(depth_frame(person_scene(hand, hand_radius_m=0.04).render(VGA), VGA, 0.0, 0))
    assert obs.status is TrackStatus.INITIALIZED
    moved = hand + [-0.25, 0.0, 0.0]  # 7.5 m/s
    (obs,) = tracker.process(depth_frame(person_scene(moved, hand_radius_m=0.04).render(VGA), VGA, 1 / 30, 1))
    assert obs.status is TrackStatus.INITIALIZED and obs.events == ("reanchored",), obs.reason
    assert np.linalg.norm(obs.position - moved) < 0.02
    (obs,) = tracker.process(depth_frame(person_scene(moved, hand_radius_m=0.04).render(VGA), VGA, 2 / 30, 2))
    assert obs.status is TrackStatus.TRACKING and np.linalg.norm(obs.position - moved) < 0.02


def test_a_hand_turning_back_next_to_another_surface_stays_tracked():
    """A hand swinging at 3 m/s turns back, a thigh-sized sphere 25 cm beyond it: the motion
    prior's guess lands nearer the thigh than the hand. Searching again where the hand was keeps
    it; the guess alone jumped 23 cm, which the tracker took for a loss."""
    start, v = np.array([0.30, 0.2, 1.0]), np.array([-3.0, 0.0, 0.0])
    hands = [start + v * k / 30 for k in range(4)]
    hands.append(hands[-1] - v / 3 / 30)
    thigh = hands[-2] + [-0.25, 0.0, 0.0]
    u, w = (int(round(c)) for c in project(SMALL, hands[0]))
    tracker = HandTracker(initializer=PixelInitializer(u, w), mount=CameraMount())
    for k, hand in enumerate(hands):
        scene = Scene().add_sphere(hand, 0.04).add_sphere(thigh, 0.08)
        (obs,) = tracker.process(depth_frame(scene.render(SMALL), SMALL, k / 30, k))
        assert obs.status is not TrackStatus.LOST, obs.reason
        assert np.linalg.norm(obs.position - hand) < 0.02


def test_bad_frames_never_crash():
    tracker = HandTracker(mount=CameraMount())
    hand = np.array([0.15, 0.05, 1.0])
    depth_m = person_scene(hand, hand_radius_m=0.04).render(SMALL)
    good = depth_frame(depth_m, SMALL, 0.0, 0)
    assert tracker.process(good)[0].status is TrackStatus.INITIALIZED
    # repeated and out-of-order frames: skipped and counted
    assert tracker.process(good) == []
    assert tracker.process(depth_frame(depth_m, SMALL, -1.0, 0)) == []
    assert tracker.stats.skipped == 2
    # float depth in meters with NaN and inf holes is tracked
    noisy = depth_m.astype(np.float32)
    rng = np.random.default_rng(0)
    noisy[rng.random(noisy.shape) < 0.05] = np.nan
    noisy[rng.random(noisy.shape) < 0.02] = np.inf
    (obs,) = tracker.process(Frame(noisy, 1.0, SMALL, 1 / 30, 1, time.perf_counter()))
    assert obs.status is TrackStatus.TRACKING and np.linalg.norm(obs.position - hand) < 0.015
    # wrong dtype and wrong shape: a LOST observation saying why
    (obs,) = tracker.process(Frame(depth_m.astype(np.int32), 1.0, SMALL, 2 / 30, 2, time.perf_counter()))
    assert obs.status is TrackStatus.LOST and "bad frame" in obs.reason and "int32" in obs.reason
    (obs,) = tracker.process(Frame(np.zeros((10, 10), np.uint16), 1.0, SMALL, 3 / 30, 3, time.perf_counter()))
    assert obs.status is TrackStatus.LOST and "bad frame" in obs.reason
    assert tracker.stats.bad == 2


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 400), st.integers(1, 4), st.sampled_from([np.float32, np.float64]), st.integers(0, 2**32 - 1))
def test_column_medians_equal_numpys(n, c, dtype, seed):
    points = np.random.default_rng(seed).normal(0.0, 2.0, (n, c)).astype(dtype)
    points[::3] = np.round(points[::3])  # ties
    np.testing.assert_array_equal(column_medians(points), np.median(points, axis=0))


def test_ray_table_matches_pinhole():
    rays = ray_table(SMALL)
    assert rays.shape == (240, 424, 2)
    np.testing.assert_allclose(rays[0, 0], [(0 - SMALL.ppx) / SMALL.fx, (0 - SMALL.ppy) / SMALL.fy], rtol=1e-6)


def test_absurd_tracker_parameters():
    with pytest.raises(ValueError, match="region_radius_m"):
        TrackerConfig(region_radius_m=5.0)
    with pytest.raises(ValueError, match="buffer_frames"):
        HandTracker(buffer_frames=0)


def test_async_initializer_passes_reanchoring_and_checks_through():
    """Wrapping an initializer that re-anchors must not turn re-anchoring (or its plausibility
    check) off."""
    hand = np.array([0.15, 0.05, 1.0])

    class Anchoring(Initializer):
        def detect(self, frame, body=None):
            return hand

        def reanchor(self, frame, body=None, current=None):
            return hand + [0.12, 0.0, 0.0]  # away from the track: the tracker restarts there

        def implausible(self, position_cam, body=None):
            return "never" if position_cam[0] > 1.0 else ""

    frame = depth_frame(person_scene(hand, hand_radius_m=0.04).render(SMALL), SMALL, 0.0, 0)
    wrapped = AsyncInitializer(Anchoring())
    np.testing.assert_array_equal(wrapped.reanchor(frame), hand + [0.12, 0.0, 0.0])
    assert wrapped.implausible(np.array([2.0, 0.0, 1.0])) == "never" and wrapped.implausible(hand) == ""
    tracker = HandTracker(initializer=wrapped, mount=CameraMount(), clock=FakeClock())
    events = []
    for k in range(12):
        f = depth_frame(person_scene(hand, hand_radius_m=0.04).render(SMALL), SMALL, k / 30, k)
        for obs in tracker.process(f) + tracker.flush():
            events += obs.events
    assert "reanchored" in events


def test_a_track_inside_a_surface_is_re_anchored_or_hidden():
    """A tracked point the initializer takes for the inside of a surface (a forearm's middle, a
    thigh) is not reported as the hand: the track moves to the end of an arm where the
    initializer finds one, else goes on HIDDEN, its position kept but not vouched for."""
    hand, other = np.array([0.15, 0.05, 1.0]), np.array([-0.12, 0.05, 1.0])
    scene = person_scene(hand, hand_radius_m=0.04)
    scene.add_sphere(other, 0.04)
    frames = [depth_frame(scene.render(SMALL), SMALL, k / 30, k) for k in range(4)]

    class Surface(Initializer):
        def __init__(self, anchor):
            self.anchor = anchor

        def detect(self, frame, body=None):
            return hand

        def reanchor(self, frame, body=None, current=None):
            return self.anchor

        def inside_surface(self, position_cam, body=None):
            return "inside" if np.linalg.norm(position_cam - hand) < 0.05 else ""

    def observe(initializer):
        tracker = HandTracker(initializer=initializer, mount=CameraMount(), clock=FakeClock(), reanchor_frames=0)
        return [o for f in frames for o in tracker.process(f) + tracker.flush()]

    hidden = observe(AsyncInitializer(Surface(None)))  # the wrapper passes the check through
    assert [o.status for o in hidden] == [TrackStatus.INITIALIZED] + [TrackStatus.HIDDEN] * 3
    assert all(o.reason == "inside" and np.linalg.norm(o.position - hand) < 0.02 for o in hidden[1:])
    moved = observe(Surface(other))
    assert [o.status for o in moved] == [TrackStatus.INITIALIZED] * 2 + [TrackStatus.TRACKING] * 2
    assert moved[1].events == ("reanchored",)
    assert all(np.linalg.norm(o.position - other) < 0.02 for o in moved[1:])


def test_a_flying_pixel_in_front_of_the_hand_is_not_the_seed():
    """Stereo depth puts lone pixels between a silhouette and the wall behind it. One lying
    nearer the predicted position than the hand's surface would be the seed of a one-point region;
    the seed is taken on a surface instead."""
    hand = POSES[0]
    depth = units(hand, VGA)
    predicted = hand + [0.0, 0.0, -0.08]  # in front of the hand, towards the camera
    u, v = (int(round(c)) for c in project(VGA, predicted))
    depth[v, u] = int(round((predicted[2] + 0.005) / DEPTH_SCALE))
    est = locate_hand(depth, DEPTH_SCALE, VGA, predicted, TrackerConfig())
    assert np.linalg.norm(est.position - hand) < 0.01
    assert len(est.region) > 100


@pytest.mark.parametrize("k", range(len(POSES)))
def test_the_shoulder_pulls_the_estimate_towards_the_end_of_the_arm(k):
    """A forearm with no hand, from a seed 10 cm up it, with no help from where the region's
    sphere cuts it: x_approx is never nearer the shoulder for knowing it, and where the forearm's
    edges tie (the second pose) the shoulder decides for the end."""
    end = POSES[k]
    shoulder, elbow, _, depth = forearm_scene(end)
    cfg = TrackerConfig(extremity_weight=0.0)
    start = end + 0.10 * (elbow - end) / np.linalg.norm(elbow - end)
    blind = locate_hand(depth, DEPTH_SCALE, VGA, start, cfg)
    told = locate_hand(depth, DEPTH_SCALE, VGA, start, cfg, shoulder)
    assert np.linalg.norm(told.approx - shoulder) >= np.linalg.norm(blind.approx - shoulder)
    assert np.linalg.norm(told.position - end) <= np.linalg.norm(blind.position - end) + 1e-6
    if k == 1:
        assert np.linalg.norm(told.position - end) < np.linalg.norm(blind.position - end) - 0.005
